"""End to end with real processes over loopback: the daemon and a stub agent as
subprocesses, the built-in sequences fed, answered and evaluated. Through the wire the
answers equal the policy's own offline answers (F = 1.0): any difference is a daemon fault."""

from __future__ import annotations

import io

import attrs
import pytest

from expert_adapters.policies import MemoryPolicy, ReactivePolicy, answers
from fakeserver.commands.demo import demo_sequences, run_loop_demo, wire_scene
from sequences.cases.scene import Scene, SeenObject


@pytest.mark.parametrize("policy", ["memory", "reactive"])
def test_demo_answers_equal_the_offline_policy(policy, tmp_path):
    out = io.StringIO()
    result = run_loop_demo(policy, 19, out=out, workdir=tmp_path, timeout=60)
    assert result["global_f"] == 1.0, out.getvalue()
    assert result["exact"] == result["cases"] == sum(len(s) for s in demo_sequences())


def test_demo_for_an_old_protocol_version(tmp_path):
    out = io.StringIO()
    result = run_loop_demo("reactive", 9, out=out, workdir=tmp_path, timeout=60)
    assert result["global_f"] == 1.0, out.getvalue()


def test_memory_policy_depends_on_history_and_reactive_does_not():
    ball = Scene((SeenObject("ball", dist=5.0, dir=40.0),))
    empty = Scene(())
    # the same empty see after a ball at 40 deg, or after nothing
    after_ball = answers(MemoryPolicy(), [ball, empty])[-1]
    cold = answers(MemoryPolicy(), [empty])[-1]
    assert after_ball != cold
    assert answers(ReactivePolicy(), [ball, empty])[-1] == answers(ReactivePolicy(), [empty])[-1]


def test_wire_scene_rounds_as_the_codec():
    s = Scene((SeenObject("ball", dist=5.04, dir=12.6),))
    w = wire_scene(s, 19)
    assert w.objects[0].dist == 5.04 and w.objects[0].dir == 13.0


async def test_a_killed_stub_leaves_its_sequence_incomplete_and_the_run_goes_on(tmp_path):
    import json
    import subprocess
    import sys

    import trio

    from fakeserver.daemon.control import handle_request
    from fakeserver.daemon.daemon import FakeServer, ServeConfig
    from sequences.cases.seqfile import sequence_to_lines

    from helpers import numbered_sequence

    server = FakeServer(ServeConfig(port=0, clock="synch", case_log=str(tmp_path / "cases.jsonl")))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        stubs = []
        for team in ("A", "B"):
            p = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "expert_adapters.stub",
                    "--port",
                    str(port),
                    "--team",
                    team,
                    "--policy",
                    "reactive",
                    "--max-seconds",
                    "60",
                ],
                stdout=subprocess.PIPE,
                text=True,
            )
            line = await trio.to_thread.run_sync(p.stdout.readline)
            assert line.startswith(f"stub: {team} ")
            stubs.append(p)
        for team in ("A", "B"):
            seq = numbered_sequence(400, f"s{team}")
            await handle_request(
                server, {"op": "feed", "sequence": list(sequence_to_lines(seq)), "to": f"{team}:1"}
            )
        with trio.fail_after(30):
            while server.core.feed_summaries("sA")[0]["presented"] < 50:
                await trio.sleep(0.01)
        stubs[0].kill()  # mid-sequence
        done_b = await server.wait("sB", timeout=60)
        done_a = await server.wait("sA", timeout=10)
        nursery.cancel_scope.cancel()
    for p in stubs:
        p.kill()
        p.wait()
    assert done_b["feeds"][0]["state"] == "done"
    assert done_a["feeds"][0]["state"] == "incomplete"
    records = [json.loads(line) for line in (tmp_path / "cases.jsonl").read_text().splitlines()]
    kept = [r for r in records if r["kind"] == "case" and r["sequence"] == "sA"]
    assert 50 <= len(kept) < 400
    assert sum(r["kind"] == "case" and r["sequence"] == "sB" for r in records) == 400


def test_run_with_a_preset_and_with_a_template(tmp_path):
    import sys

    from fakeserver.commands.demo import demo_sequences
    from fakeserver.commands.engine import ExpertSettings
    from fakeserver.commands.run import run_loop
    from sequences.cases.seqfile import write_sequences

    seqs = demo_sequences()[:2]
    path = tmp_path / "seqs.jsonl"
    write_sequences(path, seqs)
    out = io.StringIO()
    result = run_loop(
        ExpertSettings("stub-reactive", players=2, timeout=60),
        [str(path)],
        str(tmp_path / "cases.jsonl"),
        progress=False,
        out=out,
    )
    assert result["cases"] == sum(len(s) for s in seqs)
    assert all(f["state"] == "done" for f in result["feeds"])
    assert (tmp_path / "cases.logs" / "agent-2.out").exists()
    template = f"{sys.executable} -m expert_adapters.stub --host {{host}} --port {{port}} --team {{team}} --policy memory"
    result = run_loop(
        ExpertSettings(template, timeout=60),
        [str(path)],
        str(tmp_path / "cases2.jsonl"),
        progress=False,
        out=out,
    )
    assert result["cases"] == sum(len(s) for s in seqs)


def test_adapter_stops_only_what_it_started(tmp_path):
    import time

    from expert_adapters.adapter import AgentProcess, spec_from

    spec = spec_from("sh -c 'echo started {team} {unum} {port}; sleep 60'")
    agent = AgentProcess(spec, "127.0.0.1", 6000, "T", 3, False, tmp_path, 1)
    agent.start()
    out = tmp_path / "agent-1.out"
    deadline = time.monotonic() + 20  # until it has said it started (not a fixed wait)
    while not (out.exists() and out.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert agent.running
    assert agent.stop(grace=1.0) is not None and not agent.running
    assert (tmp_path / "agent-1.out").read_text().strip() == "started T 3 6000"
    with pytest.raises(ValueError, match="neither a preset"):
        spec_from("no placeholders here")


def test_cli_end_to_end_from_the_shared_traces(tmp_path):
    """import -> sequence -> connect -> run (stub subprocesses) -> evaluate, all through the
    CLI: the answers through the wire equal the policy's own offline answers (F = 1.0)."""
    import json
    import subprocess
    import sys

    from expert_adapters.policies import answers as policy_answers
    from expert_adapters.policies import make_policy
    from sequences.cases.seqfile import read_sequences, write_sequences

    from paths import DATA

    def cli(*args):
        r = subprocess.run(
            [sys.executable, "-m", "fakeserver", *args], capture_output=True, text=True, timeout=120
        )
        assert r.returncode == 0, r.stderr
        return r.stdout

    cb = tmp_path / "cb.jsonl"
    cli("import", str(DATA / "turn_last_seen_ball_carleton_1.lsf.gz"), "-o", str(cb))
    targets = tmp_path / "targets.jsonl"
    cli(
        "sequence",
        "--case-base",
        str(cb),
        "--episode",
        "turn_last_seen_ball_carleton_1",
        "--from",
        "900",
        "--to",
        "903",
        "-o",
        str(targets),
    )
    conn = tmp_path / "connect.jsonl"
    out = cli(
        "connect",
        "--case-base",
        str(cb),
        "--problems",
        str(targets),
        "--alpha",
        "0.05",
        "-o",
        str(conn),
    )
    assert "sequences" in out
    seqs = [s for s in read_sequences(conn) if all(p.scene.objects is not None for p in s.problems)]
    assert seqs
    for policy in ("reactive", "memory"):
        flat = [wire_scene(p.scene, 19) for s in seqs for p in s.problems]
        # the stub connects alone: player 1 (the memory policy searches by its number)
        acts = iter(policy_answers(make_policy(policy, "l", 1), flat))
        known = [
            attrs.evolve(s, problems=tuple(attrs.evolve(p, answer=next(acts)) for p in s.problems))
            for s in seqs
        ]
        kfile = tmp_path / f"known-{policy}.jsonl"
        write_sequences(kfile, known)
        log = tmp_path / f"cases-{policy}.jsonl"
        cli("run", "--expert", f"stub-{policy}", "--sequences", str(kfile), "-o", str(log))
        ev = json.loads(
            cli("evaluate", "--answers", str(log), "--roles", "context,connecting,target", "--json")
        )
        assert ev["global_f"] == 1.0 and ev["cases"] == sum(len(s) for s in seqs), ev


def test_run_restarts_the_experts_between_sequences(tmp_path):
    import json

    from fakeserver.commands.demo import demo_sequences
    from fakeserver.commands.engine import ExpertSettings
    from fakeserver.commands.run import run_loop
    from sequences.cases.seqfile import write_sequences

    paths = []
    for k, seq in enumerate(demo_sequences()[:3]):
        path = tmp_path / f"s{k}.jsonl"
        write_sequences(path, [seq])
        paths.append(str(path))
    log = tmp_path / "cases.jsonl"
    result = run_loop(
        ExpertSettings("stub-reactive", timeout=60, restart_between=True),
        paths,
        str(log),
        progress=False,
        out=io.StringIO(),
    )
    assert all(f["state"] == "done" for f in result["feeds"]) and len(result["feeds"]) == 3
    clients = {
        (json.loads(line)["client"]["unum"])
        for line in log.read_text().splitlines()
        if '"kind":"case"' in line
    }
    assert clients == {1, 2, 3}  # a new process, and so a new player, for each sequence
    assert (tmp_path / "cases.logs" / "agent-1.out").read_text().count("stub:") == 3


def test_the_engine_restarts_as_observed_experts_between_sequences(tmp_path):
    """restart-between with as-observed (two things the campaign engine refused together
    before run and experiment shared one): before each sequence fresh experts, each placed
    at that sequence's observed player, and every sequence presented whole."""
    import json

    from fakeserver.commands.engine import ExpertSettings
    from fakeserver.commands.run import run_loop
    from sequences.cases.seqfile import write_sequences

    from helpers import numbered_sequence

    path = tmp_path / "seqs.jsonl"
    write_sequences(path, [numbered_sequence(5, f"s{u}", team="Stub", side="l", unum=u) for u in (7, 3, 9)])
    log = tmp_path / "cases.jsonl"
    result = run_loop(
        ExpertSettings("stub-reactive", team="Stub", timeout=60, as_observed=True, restart_between=True),
        [str(path)], str(log), progress=False, out=io.StringIO(),
    )  # fmt: skip
    assert [f["state"] for f in result["feeds"]] == ["done"] * 3
    placed = {}
    for line in log.read_text().splitlines():
        rec = json.loads(line)
        if rec.get("kind") == "case":
            placed.setdefault(rec["sequence"], set()).add(rec["client"]["unum"])
    assert placed == {"s7": {7}, "s3": {3}, "s9": {9}}
    assert (tmp_path / "cases.logs" / "agent-1.out").read_text().count("stub:") == 3


def test_a_wedged_expert_is_started_again_and_its_sequences_presented_again(tmp_path):
    """An expert alive but silent while presenting (ORCA spinning for good in its time
    arithmetic) is stopped after --restart-silent cycles and started again; the sequence it
    held and the ones it finished while silent are presented whole to the fresh one."""
    import json
    import sys

    from fakeserver.commands.engine import ExpertSettings
    from fakeserver.commands.run import run_loop
    from sequences.cases.seqfile import write_sequences

    demo = {s.id: s for s in demo_sequences()}
    path = tmp_path / "s.jsonl"
    # 8 problems, wedged after 5: it finishes silent; then 24, held when the watchdog bites
    write_sequences(path, [demo["demo-connect"], demo["demo-dribble"]])
    expert = (
        f"{sys.executable} -m expert_adapters.stub --host {{host}} --port {{port}} --team {{team}} "
        f"--wedge-after 5 --wedge-flag {tmp_path / 'wedged'}"
    )
    out = io.StringIO()
    settings = ExpertSettings(expert, timeout=120, clock="realtime", time_scale=2.0, restart_silent=12)
    log = tmp_path / "cases.jsonl"
    result = run_loop(settings, [str(path)], str(log), progress=False, out=out)
    assert result["restarts"] == result["silenced"] == 1
    assert result["presented_again"] == 2 and result["unfinished"] == []
    assert "silent for" in out.getvalue() and "started again" in out.getvalue()
    ends = [json.loads(x) for x in log.read_text().splitlines() if '"sequence_end"' in x]
    assert [(e["sequence"], e["complete"]) for e in ends[:2]] == [
        ("demo-connect", True),  # answered silent: presented again
        ("demo-dribble", False),  # held by the wedged expert
    ]
    assert sorted((e["sequence"], e["complete"]) for e in ends[2:]) == [
        ("demo-connect", True),
        ("demo-dribble", True),
    ]
    # never: the silence is waited out (the sequences end, answered with nothing)
    quiet = ExpertSettings(expert, timeout=120, clock="realtime", time_scale=10.0, restart_silent=0)
    (tmp_path / "wedged").unlink()
    again = run_loop(quiet, [str(path)], str(tmp_path / "c2.jsonl"), progress=False, out=io.StringIO())
    assert again["restarts"] == 0 and all(f["state"] == "done" for f in again["feeds"])
