"""``fakeserver import``: traces and case logs to case bases.

The pairing rule (which stimuli a command answers; ``docs/casebase.md``):

* a *cycle* runs from one sense_body to the next (rcssserver sends one at the start of every
  cycle, and a see, when there is one, after it);
* the case of a cycle is: the scene of the cycle (the last see that arrived in it, or none,
  with the cycle's sense_body and what was heard in it), the agent's *first* body command sent
  in it (rcssserver executes only the first: a second one is kept with the other commands),
  and the cycle's time;
* a referee message sent in the step that opened a cycle (it arrives just before the cycle's
  sense_body) belongs to that cycle, and the case's play mode is the one in force when the
  cycle opened (a mode the referee calls inside the cycle, a ``play_on`` when a set play is
  taken, is among its hears and the next cycle's mode);
* a cycle without a body command is a case with the action ``none``; messages before the
  first sense_body (the init and the parameters) make no case.

This is the data README's rule ("a command belongs to the cycle of the latest sense_body or
see before it") made exact: a see belongs to the cycle of the sense_body before it.

Case logs of the daemon import one case per record: the problem's scene, the logged action,
the problem's original time; each (client, sequence) is an episode.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import attrs

from sequences.cases.case import Case, CaseBase, Episode, read_casebase
from sequences.cases.caselog import ClientRef, is_caselog, read_caselog
from sequences.cases.problem import Action
from sequences.cases.scene import Scene
from sequences.cases.textfiles import SequenceFileError, iter_file_lines
from sequences.store.arrow import is_store
from sequences.store.opening import load_casebase

from ..protocol import (
    BODY_COMMANDS,
    ChangePlayerType,
    Hear,
    Init,
    InitReply,
    PlayerParamMessage,
    PlayerParams,
    PlayerTypeMessage,
    See,
    SenseBody,
    ServerParamMessage,
    ServerParams,
    SynchSee,
    play_mode_of,
)
from ..protocol.numbers import c_int
from ..protocol.timing import classic_see_offsets
from .actions import action_of, other_command
from .render import body_sense, heard, seen_objects
from .trace import read_trace

__all__ = ["ImportReport", "import_trace", "import_caselog", "import_any"]


@attrs.frozen
class ImportReport:
    source: str
    lines: int
    cases: int
    actions: dict  # body action -> count of cases
    commands: dict  # every body command in the trace -> count
    dropped_second_commands: int  # body commands that were not their cycle's first
    errors: tuple  # (line, message)


#: a referee message this close before a sense_body (or, without arrival times, with no
#: other server message between them) was sent in the step that opened that cycle
REFEREE_BEFORE_S = 0.010
#: where a trace has no arrival times: the referee is heard just before the sense_body
REFEREE_OFFSET_MS = -0.1
#: play modes the referee sets at a step to restart play (their hear opens the next cycle
#: even while the clock stands still); play_on, offsides and fouls are called when a player
#: kicks, inside a cycle
_RESTARTS = ("kick_off", "free_kick", "indirect_free_kick", "corner_kick", "goal_kick", "kick_in")


def _opens_next_cycle(h: Hear, t_hear: float | None, cycle_time: int, t_next: float | None) -> bool:
    """Does a referee hear with only referee hears after it in its cycle belong to the next
    cycle (sent in the step that opened it)? By arrival time where the trace has them; else
    by its time (later than the cycle's) or its kind (a restart)."""
    if t_hear is not None and t_next is not None:
        return t_next - t_hear <= REFEREE_BEFORE_S
    mode = play_mode_of(h.message) or ""
    return h.time > cycle_time or mode.startswith(_RESTARTS)


@attrs.define
class _Cycle:
    """The cycle being read: from one sense_body to the next."""

    body: SenseBody
    t: float | None  # arrival time of its sense_body (s), where the trace has them
    mode: str  # the play mode in force when it opened (a case's play mode)
    see: See | None = None
    t_see: float | None = None
    hears: list = attrs.Factory(list)  # (Hear, offset ms or None)
    action: Action | None = None
    t_action: float | None = None  # arrival of its first body command (s), where traced
    others: list = attrs.Factory(list)


def import_trace(path: Path, episode_id: str | None = None) -> tuple[Episode, ImportReport]:
    """One observed player's trace as an episode of cases (the pairing rule above).

    Timing is kept as the trace has it: each see's offset in its cycle (from the arrival
    times of a ``.jsonl`` recording; by rcssserver's visual-check rule from which cycles had
    a see in an ``.lsf``), each hear's offset, and where the game clock stood still. A
    referee message that came in the step opening a cycle, just before its sense_body,
    belongs to that cycle (its play mode is the cycle's)."""
    path = Path(path)
    episode_id = episode_id or path.name.split(".")[0]
    r = _TraceReader()
    for line in read_trace(path):
        r.lines += 1
        if line.error:
            r.errors.append((line.lineno, line.error))
            continue
        for e in line.events:
            if line.direction == "s2c":
                r.from_server(e, line.t)
            else:
                r.from_client(e, line.t)
    if r.cur is not None:
        r.cycles.append((r.cur, r.cur.mode))
    cases = _cases(r.cycles, episode_id, r.synch_see, r.t_reply)
    game = r.game
    has_game = game["server_params"] is not None or game["player_types"]
    if has_game and r.version is not None and r.version < 8:
        game["positional"] = True  # a v7 trace: the parameters it carried, no more
    episode = Episode(
        episode_id,
        tuple(cases),
        r.team,
        r.side,
        r.unum,
        r.version,
        str(path),
        json.dumps(game, sort_keys=True) if has_game else None,
    )
    report = ImportReport(
        str(path),
        r.lines,
        len(cases),
        dict(Counter(c.action.name for c in cases)),
        dict(r.commands),
        r.dropped,
        tuple(r.errors),
    )
    return episode, report


@attrs.define
class _TraceReader:
    """A trace read message by message: the cycles closed so far, the one open, the play
    mode in force, the game's setup, the counts the report gives."""

    team: str | None = None
    side: str | None = None
    unum: int | None = None
    version: int | None = None
    synch_see: bool = False
    cycles: list = attrs.Factory(list)  # closed cycles with their play mode
    errors: list = attrs.Factory(list)
    commands: Counter = attrs.Factory(Counter)
    dropped: int = 0
    cur: _Cycle | None = None
    t_reply: float | None = None  # when the init reply came, where the trace has times
    tail: list = attrs.Factory(list)  # referee hears with no other server message after yet
    lines: int = 0
    play_mode: str = "before_kick_off"
    game: dict = attrs.Factory(
        lambda: {
            "server_params": None,
            "player_params": None,
            "player_types": [],
            "change_player_types": [],
        }
    )

    def heard_now(self, h: Hear) -> None:
        mode = play_mode_of(h.message) if h.sender == "referee" else None
        if mode is not None:
            self.play_mode = mode

    def settle_tail(self) -> None:
        for h, _t in self.tail:
            self.heard_now(h)
        self.tail.clear()

    def params_of(self, e, kind) -> dict:
        names = set(kind.names_sent(self.version or 7))
        return {k: v for k, v in e.params.as_dict().items() if k in names}

    def sense_body(self, e: SenseBody, t: float | None) -> None:
        """A new cycle opens; the referee hears that ended the last one opened this one."""
        cur = self.cur
        now = -1 if cur is None else cur.body.time
        moved = [(h, th) for h, th in self.tail if _opens_next_cycle(h, th, now, t)]
        for h, th in self.tail:
            if (h, th) not in moved:
                self.heard_now(h)
        self.tail.clear()
        if cur is not None:
            cur.hears = [(h, o) for h, o in cur.hears if all(h is not m for m, _ in moved)]
            self.cycles.append((cur, cur.mode))
        for h, _th in moved:
            self.heard_now(h)
        self.cur = cur = _Cycle(e, t, self.play_mode)
        for h, th in moved:
            offset = REFEREE_OFFSET_MS if th is None or t is None else round((th - t) * 1000.0, 1)
            cur.hears.append((h, offset))

    def from_server(self, e, t: float | None) -> None:
        kind = type(e)
        if kind is SenseBody:
            self.sense_body(e, t)
            return
        cur = self.cur
        if kind is Hear:
            if e.sender == "referee":
                self.tail.append((e, t))
            else:
                self.settle_tail()
            if cur is not None:
                offset = None
                if t is not None and cur.t is not None:
                    offset = round((t - cur.t) * 1000.0, 1)
                cur.hears.append((e, offset))
            return
        self.settle_tail()
        game = self.game
        if kind is See:
            if cur is not None:
                cur.see, cur.t_see = e, t
        elif kind is InitReply:
            self.side, self.unum = e.side, e.unum
            self.t_reply = t
        elif kind is ServerParamMessage and game["server_params"] is None:
            game["server_params"] = self.params_of(e, ServerParams)
        elif kind is PlayerParamMessage and game["player_params"] is None:
            game["player_params"] = self.params_of(e, PlayerParams)
        elif kind is PlayerTypeMessage:
            game["player_types"].append(e.player_type.as_dict())
        elif kind is ChangePlayerType:
            game["change_player_types"].append([e.unum, e.type_id])

    def from_client(self, e, t: float | None) -> None:
        kind = type(e)
        if kind is Init:
            self.team, self.version = e.team, c_int(e.version)
            self.synch_see = self.version >= 18
            return
        if kind is SynchSee:
            self.synch_see = True
        cur = self.cur
        if kind in BODY_COMMANDS:
            self.commands[action_of(e).name] += 1
            if cur is None:
                return  # before the first cycle (the initial move)
            if cur.action is None:
                cur.action, cur.t_action = action_of(e), t
                return
            self.dropped += 1
        if cur is not None:
            cur.others.append(other_command(e))


def _cases(
    cycles: list[tuple[_Cycle, str]], episode_id: str, synch_see: bool, t_reply: float | None
) -> list[Case]:
    """The cases of the read cycles, with the see offsets (rcssserver's rule where the trace
    has no arrival times) and the clock's stops."""
    timed = all(c.t is not None for c, _ in cycles)
    if timed:
        see_offsets = [
            None if c.see is None else round((c.t_see - c.t) * 1000.0, 1) for c, _ in cycles
        ]
    elif synch_see:
        see_offsets = [None if c.see is None else 0.0 for c, _ in cycles]
    else:
        see_offsets = classic_see_offsets(
            [c.see is not None for c, _ in cycles],
            [(c.body.view_width, c.body.view_quality) for c, _ in cycles],
        )
    lengths: list[float | None] = [None] * len(cycles)  # the last one's end is not traced
    if timed:
        for j in range(len(cycles) - 1):
            lengths[j] = round((cycles[j + 1][0].t - cycles[j][0].t) * 1000.0, 2)
    out: list[Case] = []
    for (c, mode), see_offset, cycle_ms in zip(cycles, see_offsets, lengths, strict=True):
        act = c.action if c.action is not None else Action()
        if c.others:
            act = attrs.evolve(act, others=tuple(c.others))
        scene = Scene(
            None if c.see is None else seen_objects(c.see),
            body_sense(c.body),
            tuple(attrs.evolve(heard(h), offset_ms=o) for h, o in c.hears),
        )
        stopped = bool(out) and out[-1].time == c.body.time
        since = None if t_reply is None or c.t is None else round((c.t - t_reply) * 1000.0, 2)
        answer = None if c.t_action is None or c.t is None else round((c.t_action - c.t) * 1000.0, 2)
        out.append(
            Case(
                scene,
                act,
                c.body.time,
                episode_id,
                len(out),
                mode,
                see_offset,
                stopped,
                cycle_ms,
                since,
                answer,
            )
        )
    return out


def import_caselog(path: Path) -> tuple[list[Episode], ImportReport]:
    """The daemon's case log: one case per record (the problem's scene, the logged action,
    the problem's original time), an episode per (client, sequence, feed)."""
    name = str(path)
    log = read_caselog(path)
    episodes: dict[tuple, list[Case]] = {}
    meta: dict[tuple, ClientRef] = {}
    for rec in log.cases:
        key = (rec.client.team, rec.client.unum, rec.sequence, rec.feed)
        eid = "_".join(str(k) for k in key)
        cases = episodes.setdefault(key, [])
        meta.setdefault(key, rec.client)
        p = rec.problem
        cases.append(Case(p.scene, rec.action, p.time, eid, len(cases), p.play_mode))
    out = [
        Episode(
            "_".join(str(k) for k in key),
            tuple(cases),
            meta[key].team,
            meta[key].side,
            meta[key].unum,
            meta[key].version,
            name,
        )
        for key, cases in episodes.items()
    ]
    total = [c for e in out for c in e.cases]
    errors = tuple((e.line, str(e)) for e in log.errors)
    report = ImportReport(
        name, _count_lines(path), len(total), dict(Counter(c.action.name for c in total)), {}, 0, errors
    )
    return out, report


def _count_lines(path: Path) -> int:
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


def import_any(paths: list[Path]) -> tuple[CaseBase, list[ImportReport]]:
    episodes = []
    reports = []
    for p in paths:
        p = Path(p)
        if is_store(p):  # a stored case base: its episodes join the output as they are
            cb = load_casebase(p)
            acts = cb.action_counts()
            reports.append(ImportReport(str(p), len(cb), len(cb), dict(acts), {}, 0, ()))
            episodes += cb.episodes
            continue
        try:
            first = next(iter(iter_file_lines(p)), (0, ""))[1]
        except SequenceFileError:
            first = ""  # a trace (latin-1, perhaps cut short): its import says what is wrong
        if first.startswith('{"kind"') and '"casebase"' in first[:40]:
            # a case base already: its episodes join the output as they are
            cb = read_casebase(p)
            episodes += cb.episodes
            n = sum(len(e.cases) for e in cb.episodes)
            acts = Counter(c.action.name for e in cb.episodes for c in e.cases)
            reports.append(ImportReport(str(p), _count_lines(p), n, dict(acts), {}, 0, ()))
            continue
        if p.name.endswith(".jsonl") and is_caselog(p):
            eps, rep = import_caselog(p)
            episodes += eps
        else:
            ep, rep = import_trace(p)
            episodes.append(ep)
        reports.append(rep)
    return CaseBase(tuple(episodes)), reports
