"""The imitation agent: a case-based player on the codec's client side, for any rcssserver.

    fakeserver imitate --case-base CB --host H --port P --team T [--players N] [--goalie]
                       [--version V] [--threshold T] [--k K] [--adapt direction|none]
                       [--log-uncovered problems.jsonl]

Each of its N players connects as a real agent does (init, then the server's dedicated port),
and every cycle builds its scene as the case base's importer does (the see that came in the
cycle, or none; the sense_body; what it heard), retrieves and adapts an action with
:class:`sequences.active.imitation.Imitator`, and sends it as the cycle's body command:

* it asks for synch-see (older versions) and ``--view`` (the command's default: the view
  width most of the case base's cases had);
* it acts when the cycle's see comes (the case base has that see); in a cycle without a see, at
  ``--act-after`` ms after the sense_body, on a scene without a see (as such cycles are in
  the case base); in synch mode at ``(think)`` at the latest, then ``(done)``;
* before a kick-off (``before_kick_off`` and after a goal) each player moves once to its
  place in a 4-4-2 formation (the first player the goalie with ``--goalie``), and is then left
  to the case base;
* ``(bye)`` when the referee says ``time_over``, after ``--max-seconds``, or on SIGINT/SIGTERM.

Runtime identification: a stimulus whose best similarity is below T is written at once to
``--log-uncovered`` in the format ``fakeserver mine`` writes (reasons ``uncovered``; the scene,
time, play mode, best similarity and nearest case), so ``fakeserver connect`` takes it as it
is. A summary at the end (and ``--status-every`` lines on the way) says how many stimuli were
below T, per player.
"""

from __future__ import annotations

import contextlib
import selectors
import signal
import socket
import sys
import time

import attrs

from fakeserver.bridge.actions import command_of
from fakeserver.bridge.render import body_sense, heard, seen_objects
from fakeserver.protocol import (
    Bye,
    ChangeView,
    ClientConnection,
    Done,
    Hear,
    Init,
    InitReply,
    MessageParseError,
    See,
    SenseBody,
    SynchSee,
    Think,
)
from fakeserver.protocol.events import Move
from sequences.active.imitation import Decision, Imitator
from sequences.active.mining import ProblemOfInterest, ProblemsWriter
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense, Scene

__all__ = ["FORMATION", "Player", "run_players"]

#: where each unum moves before a kick-off (own half, x < 0), a plain 4-4-2
FORMATION = {
    1: (-50.0, 0.0),
    2: (-35.0, -20.0),
    3: (-36.0, -7.0),
    4: (-36.0, 7.0),
    5: (-35.0, 20.0),
    6: (-20.0, -22.0),
    7: (-21.0, -7.0),
    8: (-21.0, 7.0),
    9: (-20.0, 22.0),
    10: (-8.0, -6.0),
    11: (-8.0, 6.0),
}
_KICK_OFF_MODES = ("before_kick_off",)


@attrs.define(eq=False)
class Player:
    """One imitating player's state between datagrams (no sockets: :func:`run_players` feeds it)."""

    team: str
    version: int
    imitator: Imitator
    act_after: float  # s after the sense_body, for a cycle without a see
    view: str = "narrow"  # the view width it asks for (narrow: a see every cycle, synch-see)
    conn: ClientConnection = attrs.field(init=False)
    side: str | None = None
    unum: int | None = None
    play_mode: str = "before_kick_off"
    time: int = -1  # the sense_body's
    body: BodySense = attrs.Factory(BodySense)
    see: tuple | None = None  # this cycle's see
    heard_now: list = attrs.Factory(list)
    cycle_started: float | None = None
    decided: bool = True  # this cycle's body command chosen
    moved: bool = False  # moved to its place for the coming kick-off
    cycles: int = 0
    uncovered: int = 0
    decisions: int = 0
    decide_s: float = 0.0
    done: bool = False
    #: called with (player, scene, decision) for a stimulus below the threshold
    on_uncovered: object = None

    def __attrs_post_init__(self) -> None:
        self.conn = ClientConnection(self.version)

    def init(self, goalie: bool) -> bytes:
        return self.conn.send(Init(self.team, float(self.version), goalie))

    # what to send (a list of datagrams) for each event
    def on_event(self, event, now: float) -> list[bytes]:
        t = type(event)
        out: list[bytes] = []
        if t is InitReply:
            self.side, self.unum, self.play_mode = event.side, event.unum, event.play_mode
            if self.version < 18:
                out.append(self.conn.send(SynchSee()))
            if self.view != "normal":
                out.append(self.conn.send(ChangeView(self.view)))
        elif t is SenseBody:
            out += self._finish_cycle()  # a cycle not decided yet: decide on what it had
            self.time, self.body = event.time, body_sense(event)
            self.see, self.heard_now = None, []
            self.cycle_started, self.decided = now, False
            self.cycles += 1
            out += self._kick_off_move()
        elif t is See:
            if event.time == self.time and not self.decided:
                self.see = seen_objects(event)
                out += self._decide()
        elif t is Hear:
            self.heard_now.append(heard(event))
            if event.sender == "referee" and event.message:
                self._referee(event.message)
        elif t is Think:
            out += self._finish_cycle()
            out.append(self.conn.send(Done()))
        return out

    def _referee(self, mode: str) -> None:
        if mode == "time_over":
            self.done = True
            return
        if mode.startswith(("foul_", "yellow_card", "red_card")):
            return  # a call, not a play mode
        if mode.startswith("goal_") and not mode.startswith("goal_kick"):
            mode = "before_kick_off"  # after a goal the players go back for the kick-off
        if mode in _KICK_OFF_MODES and self.play_mode not in _KICK_OFF_MODES:
            self.moved = False
        self.play_mode = mode

    def deadline(self) -> float | None:
        """When a cycle not decided yet (no see came) is decided: ``act_after`` after its
        sense_body; None when there is none."""
        if self.decided or self.cycle_started is None:
            return None
        return self.cycle_started + self.act_after

    def due(self, now: float) -> list[bytes]:
        """A cycle without a see, decided at its deadline."""
        deadline = self.deadline()
        return self._decide() if deadline is not None and now >= deadline else []

    def _finish_cycle(self) -> list[bytes]:
        return self._decide() if self.deadline() is not None else []

    def _kick_off_move(self) -> list[bytes]:
        if self.play_mode not in _KICK_OFF_MODES or self.moved or self.unum is None:
            return []
        self.moved = True
        x, y = FORMATION.get(self.unum, (-10.0, 0.0))
        self.decided = True
        return [self.conn.send(Move(x, y))]

    def scene(self) -> Scene:
        return Scene(self.see, self.body, tuple(self.heard_now))

    def _decide(self) -> list[bytes]:
        self.decided = True
        scene = self.scene()
        started = time.perf_counter()
        d = self.imitator.decide(scene, self.team)
        self.decide_s += time.perf_counter() - started
        self.decisions += 1
        if not d.covered:
            self.uncovered += 1
            if self.on_uncovered is not None:
                self.on_uncovered(self, scene, d)
        command = command_of(d.action)
        return [] if command is None else [self.conn.send(command)]


def run_players(
    imitator: Imitator,
    host: str,
    port: int,
    team: str,
    players: int = 1,
    goalie: bool = False,
    version: int = 19,
    act_after_ms: float = 40.0,
    view: str = "narrow",
    log_uncovered: str | None = None,
    max_seconds: float = 3600.0,
    status_every: float = 0.0,
    out=None,
) -> dict:
    """Connect ``players`` imitating players and play until time_over, ``max_seconds`` or a
    signal; returns the summary (also printed)."""
    out = sys.stdout if out is None else out
    sel = selectors.DefaultSelector()
    states: list[tuple[Player, socket.socket]] = []
    writer = None
    if log_uncovered:
        writer = ProblemsWriter(
            log_uncovered,
            {"source": "runtime", "team": team, "threshold": imitator.threshold, "k": imitator.k},
        )
    uncovered = _uncovered_logger(imitator, writer, team)
    stop = {"now": False}

    def on_signal(_sig, _frame):
        stop["now"] = True

    old = [signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)]
    try:
        for i in range(players):
            p = Player(team, version, imitator, act_after_ms / 1000.0, view, on_uncovered=uncovered)
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "", 0))
            sock.setblocking(False)
            sock.sendto(p.init(goalie and i == 0), (host, port))
            states.append((p, sock))
            sel.register(sock, selectors.EVENT_READ, (p, sock))
        servers: dict[int, tuple] = {}
        _play(states, sel, servers, stop, max_seconds, status_every, out)
        for p, sock in states:
            if id(p) in servers:
                with contextlib.suppress(OSError):
                    sock.sendto(p.conn.send(Bye()), servers[id(p)])
    finally:
        for s, h in zip((signal.SIGINT, signal.SIGTERM), old, strict=True):
            signal.signal(s, h)
        for _p, sock in states:
            sock.close()
        if writer is not None:
            writer.close()
    print(_status_line(states, final=True), file=out, flush=True)
    return _summary(states, imitator, log_uncovered, team)


def _uncovered_logger(imitator: Imitator, writer, team: str):
    """What a player calls with a problem below the threshold: written as a problem of
    interest when there is a writer."""
    counts = imitator.index.case_base.action_counts()  # once: the case base does not change
    total = max(1, sum(counts.values()))

    def uncovered(player: Player, scene: Scene, d: Decision) -> None:
        if writer is None:
            return
        poi = ProblemOfInterest(
            f"runtime:{team}_{player.side}_{player.unum}",
            player.cycles,
            player.time,
            ("uncovered",),
            d.similarity,
            d.nearest,
            d.action.name,
            counts.get(d.action.name, 0) / total,
            team,
        )
        writer.write(poi, Problem(scene, player.time, player.play_mode, "target"))

    return uncovered


def _play(states, sel, servers, stop, max_seconds, status_every, out) -> None:
    """The players' loop: what arrives, what is due, the status line, until every player is
    done, ``max_seconds`` or a signal."""
    started = time.monotonic()
    next_status = started + status_every if status_every > 0 else None
    while not stop["now"] and time.monotonic() - started < max_seconds:
        if states and all(p.done for p, _s in states):
            break
        now = time.monotonic()
        deadlines = [d for p, _s in states if (d := p.deadline()) is not None]
        wait = max(0.0, min([0.2, *(d - now for d in deadlines)]))
        for key, _ev in sel.select(wait):
            p, sock = key.data
            _read_socket(p, sock, servers)
        now = time.monotonic()
        for p, sock in states:
            if id(p) in servers:
                for dg in p.due(now):
                    sock.sendto(dg, servers[id(p)])
        if next_status is not None and now >= next_status:
            next_status += status_every
            print(_status_line(states), file=out, flush=True)


def _read_socket(p: Player, sock: socket.socket, servers: dict) -> None:
    """Every datagram waiting on a player's socket, through the player; its answers sent to
    the dedicated port its init reply came from."""
    while True:
        try:
            data, addr = sock.recvfrom(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # the server's port is gone
            p.done = True
            return
        if p.unum is None:
            servers[id(p)] = addr  # the dedicated port the init reply came from
        elif addr != servers.get(id(p)):
            continue
        try:
            event = p.conn.receive_datagram(data)
        except MessageParseError as exc:
            print(f"imitate: cannot read a datagram: {exc}", file=sys.stderr)
            continue
        if p.unum is None and not isinstance(event, InitReply):
            print(f"imitate: init refused: {event}", file=sys.stderr)
            p.done = True
            continue
        for dg in p.on_event(event, time.monotonic()):
            sock.sendto(dg, servers[id(p)])


def _summary(states, imitator: Imitator, log_uncovered, team: str) -> dict:
    def mean_ms(p: Player):
        return round(1000.0 * p.decide_s / p.decisions, 3) if p.decisions else None

    players = [
        {
            "team": team,
            "side": p.side,
            "unum": p.unum,
            "cycles": p.cycles,
            "decisions": p.decisions,
            "uncovered": p.uncovered,
            "mean_decision_ms": mean_ms(p),
        }
        for p, _s in states
    ]
    return {
        "players": players,
        "threshold": imitator.threshold,
        "log_uncovered": log_uncovered,
        "decisions": sum(p["decisions"] for p in players),
        "uncovered": sum(p["uncovered"] for p in players),
    }


def _status_line(states, final: bool = False) -> str:
    parts = [
        f"{p.side or '?'}{p.unum or '?'}: {p.uncovered}/{p.decisions} below T" for p, _s in states
    ]
    total = sum(p.decisions for p, _s in states)
    below = sum(p.uncovered for p, _s in states)
    head = "imitate: done" if final else "imitate:"
    return f"{head} {below} of {total} stimuli below T ({'; '.join(parts)})"
