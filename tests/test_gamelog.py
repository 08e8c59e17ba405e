"""Game logs (.rcg) of what the experts were shown, and monitors that follow an expert.

The text format is checked against ``tests/data/rcssserver19.rcg``, a game log rcssserver 19
wrote itself (tests/data/README.md says how it was made); the frames against the
localisation the world connectors use; the daemon's game logs against the offline command
on the same case log."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import trio
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.core.gamelog import GameLog
from fakeserver.core.monitor import monitor_params
from fakeserver.core.options import parse_rcss_options
from fakeserver.protocol import rcg
from fakeserver.protocol.rcg import RcgError, read_rcg
from sequences.cases.caselog import CaseRecord, iter_caselog
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.cases.seqfile import write_sequences
from sequences.connecting.build import case_problem
from sequences.connecting.shown import ShownWorld, worlds
from sequences.connecting.world import localise

from helpers import ScriptedAgent
from paths import DATA

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "tests" / "data" / "rcssserver19.rcg"


@pytest.fixture(scope="module")
def helios_cb():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(DATA / "helios_base_l_7.jsonl.gz")])
    return cb


def _params():
    return monitor_params(parse_rcss_options([]))


# -- the format, against rcssserver's own ----------------------------------------------------


def test_rcssservers_own_game_log_is_read_and_written_back_byte_for_byte():
    text = REAL.read_text()
    lines = text.split("\n")
    recs = read_rcg(text, str(REAL))
    kinds = [r.kind for r in recs]
    assert kinds[:4] == ["header", "server_param", "player_param", "player_type"]
    assert kinds.count("player_type") == 18 and recs[0].fields == (6,)
    shows = [r for r in recs if r.kind == "show"]
    assert len(shows) == 30 and all(len(r.show.players) == 22 for r in shows)
    for r in shows:
        assert rcg.log_show(6, r.time, r.show.ball, r.show.players) == lines[r.line - 1] + "\n"
    first = next(r for r in recs if r.kind == "playmode")
    assert rcg.log_playmode(first.time, first.fields[0]) == lines[first.line - 1] + "\n"
    team = next(r for r in recs if r.kind == "team")
    assert rcg.log_team(team.time, *team.fields) == lines[team.line - 1] + "\n"
    msg = next(r for r in recs if r.kind == "msg")
    assert rcg.log_msg(msg.time, msg.fields[1], msg.fields[0]) == lines[msg.line - 1] + "\n"


def test_the_header_carries_the_parameters_rcssserver_writes():
    """The same parameter names in the same order as rcssserver 19's own log."""
    real = {r.kind: r.fields[0] for r in read_rcg(REAL.read_text()) if r.kind.endswith("_param")}
    ours = read_rcg(GameLog("T", "l", 1, _params()).header() + "")
    mine = {r.kind: r.fields[0] for r in ours if r.kind.endswith("_param")}
    for kind in ("server_param", "player_param"):
        names = lambda text: [p.split(" ")[0] for p in text.split("(")[2:]]  # noqa: E731
        assert names(mine[kind]) == names(real[kind]), kind


@pytest.mark.parametrize(
    "line, why",
    [
        ("(show 1 ((b) 0 0 0))", "the ball"),
        ("(show 1 ((b) 0 0 0 0) ((l 1) 0 0x1 1 2))", "player at column"),
        ("(nonsense 1 2)", "known form"),
        ("(show 1 ((b) 0 0 0 0", "parenthesised"),
    ],
)
def test_a_line_off_the_grammar_is_named(line, why):
    with pytest.raises(RcgError, match=f"x.rcg:2: .*{why}"):
        read_rcg(f"ULG6\n{line}\n", "x.rcg")
    with pytest.raises(RcgError, match="x.rcg:1: .*ULG"):
        read_rcg("ULG9\n", "x.rcg")


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from("lr"),
            st.integers(1, 11),
            st.floats(-60, 60, allow_nan=False),
            st.floats(-40, 40, allow_nan=False),
            st.floats(-180, 180, allow_nan=False),
        ),
        max_size=22,
    ),
    st.floats(-60, 60, allow_nan=False),
)
def test_shows_read_back_within_quantisation(players, bx):
    ps = [rcg.ShowPlayer(s, n, 0, 1, x, y, body=b) for s, n, x, y, b in players]
    text = "ULG6\n" + rcg.log_show(6, 7, rcg.ShowBall(bx, 1.0), ps)
    (show,) = [r.show for r in read_rcg(text) if r.kind == "show"]
    assert show.time == 7 and abs(show.ball.x - bx) <= 5e-5 + 1e-9 * abs(bx)
    for a, b in zip(ps, show.players, strict=True):
        assert (a.side, a.unum) == (b.side, b.unum)
        assert abs(a.x - b.x) <= 5e-5 + 5e-6 * abs(a.x) and abs(a.y - b.y) <= 5e-5 + 5e-6 * abs(a.y)
        assert abs(a.body - b.body) <= 5e-4 + 5e-6 * abs(a.body)


# -- frames: what an expert was shown, on the field ------------------------------------------


def _flag(marker, dist, direction):
    return SeenObject("flag", tuple(marker), dist=dist, dir=direction)


def _problem(objects, mode="play_on"):
    return Problem(Scene(tuple(objects), BodySense(head_angle=0.0)), play_mode=mode)


def test_frames_place_the_observer_the_ball_and_players_and_keep_the_unseen_a_while():
    flags = [_flag(("c",), 10.0, 0.0), _flag(("c", "t"), 35.0, -73.4), _flag(("r", "t"), 60.0, -34.0)]
    ball = SeenObject("ball", dist=5.0, dir=0.0)
    mate = SeenObject("player", team="Us", unum=4, dist=8.0, dir=20.0)
    them = SeenObject("player", team="Them", dist=6.0, dir=-10.0)  # no number: the first free
    w = ShownWorld("l", 7, "Us", keep=2)
    f0 = w.step(_problem([*flags, ball, mate, them]))
    pose = localise(_problem(flags).scene)
    assert (f0.observer.x, f0.observer.y) == pytest.approx((pose.x, pose.y))
    assert math.hypot(f0.ball.x - pose.x, f0.ball.y - pose.y) == pytest.approx(5.0)
    assert [(p.side, p.unum) for p in f0.players] == [("l", 4), ("r", 1)] and f0.opponent == "Them"
    f1 = w.step(_problem(flags))  # nothing seen: the numbered player and the ball stay, aged
    assert [(p.side, p.unum, p.age) for p in f1.players] == [("l", 4, 1)] and f1.ball.age == 1
    w.step(_problem(flags))
    f3 = w.step(_problem(flags))  # older than keep: gone
    assert f3.players == () and f3.ball is None
    blind = w.step(_problem([]))  # not localised: the observer stays where it was, aged
    assert blind.observer.age == 1 and blind.observer.x == pytest.approx(pose.x)
    # on the right the field's coordinates are the mirror of the observer's own
    r = ShownWorld("r", 7, "Us").step(_problem([*flags, ball, mate]))
    assert (r.observer.x, r.observer.y) == pytest.approx((-pose.x, -pose.y))
    assert r.observer.side == "r" and [(p.side, p.unum) for p in r.players] == [("r", 4)]


def _reference_step(w: ShownWorld, problem: Problem):
    """One problem placed by the connectors' own world (``world_of``), not the batch."""
    from sequences.connecting.world import world_of

    world = world_of(problem.scene)
    if world is None:
        return w.track(problem.play_mode, None, ())
    movers = tuple(
        (o, float(world.xy[m, 0]), float(world.xy[m, 1]), float(world.vel[m, 0]),
         float(world.vel[m, 1]), float(world.body[m]))
        for m, o in enumerate(world.objects)
    )  # fmt: skip
    p = world.pose
    return w.track(problem.play_mode, (p.x, p.y, p.body, p.neck, *world.v), movers)


def test_frames_of_a_real_stretch_at_once_equal_one_by_one(helios_cb):
    e = helios_cb.episodes[0]
    problems = [case_problem(c) for c in e.cases[:600]]
    one, batch = ShownWorld("r", e.unum, e.team), ShownWorld("r", e.unum, e.team)
    for p, placed in zip(problems, worlds(problems), strict=True):
        a, b = _reference_step(one, p), batch.track(p.play_mode, *placed)
        assert len(a.players) == len(b.players) and (a.observer is None) == (b.observer is None)
        for x, y in zip((a.observer, a.ball, *a.players), (b.observer, b.ball, *b.players), strict=True):
            if x is None:
                assert y is None
                continue
            assert (x.side, x.unum, x.age) == (y.side, y.unum, y.age)
            assert (x.x, x.y, x.vx, x.vy) == pytest.approx((y.x, y.y, y.vx, y.vy), abs=1e-9)


# -- the daemon's game logs, the offline command, the monitor's followed world ---------------


async def test_the_daemon_writes_each_experts_game_log_as_the_offline_command_does(tmp_path, helios_cb, daemon):
    e = helios_cb.episodes[0]
    from sequences.connecting.build import episode_stretch

    seq = episode_stretch(helios_cb, e.id, 300, 340, seq_id="stretch")
    write_sequences(tmp_path / "seq.jsonl", [seq])
    log = tmp_path / "cases.jsonl"
    args = ["--time-scale", "5", "--case-log", str(log), "--game-log", str(tmp_path / "games")]
    server = await trio.to_thread.run_sync(lambda: daemon(args))
    port = server.port
    try:
        agent = ScriptedAgent(port, team="Watched")
        await agent.connect()
        mon = trio.socket.socket(type=trio.socket.SOCK_DGRAM)
        await mon.bind(("127.0.0.1", 0))
        await mon.sendto(b"(dispinit version 5)\0", ("127.0.0.1", port))
        shows = []

        async def watch():
            while True:
                data, _ = await mon.recvfrom(65536)
                if data.startswith(b"(show"):
                    shows.append(data.rstrip(b"\0").decode())

        async with trio.open_nursery() as nursery:
            nursery.start_soon(agent.run, 20.0)
            nursery.start_soon(watch)
            fed = await trio.to_thread.run_sync(lambda: subprocess.run(
                [sys.executable, "-m", "fakeserver", "feed", str(tmp_path / "seq.jsonl"), "--wait",
                 "--timeout", "20", *server.control_args], capture_output=True, text=True))  # fmt: skip
            nursery.cancel_scope.cancel()
        agent.close()
        mon.close()
    finally:
        server.stop(grace=30)
    assert fed.returncode == 0, fed.stderr
    live = tmp_path / "games" / "Watched-l1.rcg"
    cases = [r for r in iter_caselog(log) if isinstance(r, CaseRecord)]
    recs = read_rcg(live.read_text(), str(live))
    shown = [r for r in recs if r.kind == "show"]
    assert len(shown) == len(cases) == len(seq)
    assert [r.time for r in shown] == [c.cycle for c in cases]
    # the expert where its problem's flags put it, within the log's quantisation
    for r, c in zip(shown, cases, strict=True):
        pose = localise(c.problem.scene)
        me = next(p for p in r.show.players if (p.side, p.unum) == ("l", 1))
        if pose is not None:
            assert (me.x, me.y) == pytest.approx((pose.x, pose.y), abs=6e-5) and me.state & 1
    steps = [r.fields[1] for r in recs if r.kind == "msg" and " step " in r.fields[1]]
    assert steps[0].startswith("stretch step 0 ") and len(steps) == len(seq)
    assert all(f"answered {c.action.name}" in m for m, c in zip(steps, cases, strict=True))
    # the offline command makes the same file from the case log
    out = subprocess.run(
        [sys.executable, "-m", "fakeserver", "gamelog", str(log), "-o", str(tmp_path / "offline"),
         "--sequences", str(tmp_path / "seq.jsonl")], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "offline" / "Watched-l1.rcg").read_text() == live.read_text()
    # a monitor was shown the followed expert's world while it was presented
    parsed = [r.show for r in read_rcg("ULG5\n" + "\n".join(shows) + "\n") if r.kind == "show"]
    world = [x for x in parsed if len(x.players) == 22]  # idle shows list the roster only
    assert len(world) >= len(seq) // 2 and sum(x.ball != rcg.ShowBall() for x in world) > len(world) // 2
    assert all(x.time in {c.cycle for c in cases} for x in world)


def test_game_log_without_case_log_and_a_bad_follow_are_refused(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fakeserver", "serve", "--monitor-follow", "x"],
                       capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 2 and "--monitor-follow wants TEAM:UNUM" in r.stderr
    (tmp_path / "a-file").write_text("")
    r = subprocess.run([sys.executable, "-m", "fakeserver", "serve", "--case-log", str(tmp_path / "c.jsonl"),
                        "--game-log", str(tmp_path / "a-file")], capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 1 and f"--game-log {tmp_path / 'a-file'}: cannot make the folder" in r.stderr
    missing = subprocess.run(
        [sys.executable, "-m", "fakeserver", "gamelog", str(tmp_path / "none.jsonl"), "-o", str(tmp_path)],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert missing.returncode == 1 and "none.jsonl: cannot read: no such file" in missing.stderr


def test_followed_world_switches_over_the_control_socket():
    from fakeserver.core.monitor import FollowedWorld

    class C:
        def __init__(self, cid, team, unum):
            from fakeserver.core.roster import Slot

            self.id, self.slot = cid, Slot(team, "l", unum, 19)

    a, b = C(1, "A", 1), C(2, "B", 3)
    f = FollowedWorld()
    assert f.followed([a, b]) is a  # the first expert by default
    f.follow(("B", 3))
    assert f.followed([a, b]) is b
    f.follow(("B", 9))
    assert f.followed([a, b]) is None
    assert f.show(5, 1, [a, b], None, lambda cid: None) is None  # nobody followed: the plain show


def test_a_monitor_is_shown_the_followed_world_or_the_plain_show_with_the_body_sensed():
    """Sans-IO: a monitor while one expert is presented a problem: following it, its world;
    following the other (idle) one, the plain show, with the presented expert's stamina."""
    from fakeserver.core.servercore import ServerCore
    from fakeserver.protocol import ClientConnection, Init

    from helpers import numbered_sequence

    core = ServerCore()
    a = core.receive_init_port(("127.0.0.1", 40001), ClientConnection(19).send(Init("A", 19.0)))
    core.receive_init_port(("127.0.0.1", 40002), ClientConnection(19).send(Init("B", 19.0)))
    core.receive_init_port(("127.0.0.1", 40003), b"(dispinit version 5)\0")
    mon = next(iter(core.monitors))
    seq = numbered_sequence(6, "s", team="A")
    feed = core.queue.new(seq, "test", ("A", 1))
    feed.prepare({19})
    core.queue.enqueue(feed)
    assert a.outputs

    def shows(k):
        core.begin_cycle(k)
        return [s.data.rstrip(b"\0").decode() for s in core.cycle_rest(k).sends if s.client == mon]

    core.followed.follow(("B", 1))
    seen = [x for k in range(3) for x in shows(k)]
    assert seen and all("((l 1) 0 0x1 -3 -37 " in x for x in seen)  # the plain show
    core.followed.follow(("A", 1))
    world = [x for k in range(3, 6) for x in shows(k)]
    parsed = [r.show for r in read_rcg("ULG5\n" + "\n".join(world) + "\n") if r.kind == "show"]
    assert parsed and all(len(x.players) == 22 for x in parsed)


def test_plot_draws_a_show_of_a_game_log_and_names_a_bad_line(tmp_path, capsys):
    from fakeserver.commands.cli import main

    assert main(["plot", "--rcg", str(REAL), "--time", "12", "-o", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG" and "(time 12)" in capsys.readouterr().out
    bad = tmp_path / "bad.rcg"
    bad.write_text("ULG6\n(show 1 ((b) 0 0 0))\n")
    assert main(["plot", "--rcg", str(bad), "-o", str(tmp_path / "b.png")]) == 1
    assert f"{bad}:2: " in capsys.readouterr().err and not (tmp_path / "b.png").exists()
    assert main(["plot", "--rcg", str(REAL), "--time", "999", "-o", str(tmp_path / "c.png")]) == 1
    assert "no show at time 999" in capsys.readouterr().err
    assert main(["plot", "--rcg", str(tmp_path / "none.rcg"), "-o", str(tmp_path / "d.png")]) == 1
    err = capsys.readouterr().err
    assert err.count(str(tmp_path / "none.rcg")) == 1 and "no such file" in err  # named once


def test_the_worker_waits_a_little_for_a_sequences_team_still_on_its_way(monkeypatch):
    """team_of asked before the team's line came waits for it: the line is written at the
    first moment team_of waits (its first sleep), not after a window of real time."""
    import os
    import types

    from fakeserver.daemon import gamelogs
    from fakeserver.daemon.gamelogs import Teams

    r, w = os.pipe()
    teams = Teams(os.fdopen(r))
    waited = []

    def sleep(seconds):
        if not waited:  # team_of found no team yet and waits: now the line comes
            waited.append(seconds)
            os.write(w, b'{"sequence": "s", "team": "HELIOS_base"}\n')
        time.sleep(seconds)

    monkeypatch.setattr(gamelogs, "time", types.SimpleNamespace(sleep=sleep, monotonic=time.monotonic))
    assert teams.team_of("s", wait=30) == "HELIOS_base"
    assert waited  # it did wait: the team was not there when it was asked
    os.close(w)
    assert teams.done.wait(30)
    assert teams.team_of("other") is None  # its stream closed: nothing more will come
