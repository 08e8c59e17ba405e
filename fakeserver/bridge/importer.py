"""``fakeserver import``: traces and case logs to case bases.

The pairing rule (which stimuli a command answers; ``docs/casebase.md``):

* a *cycle* runs from one sense_body to the next (rcssserver sends one at the start of every
  cycle, and a see, when there is one, after it);
* the case of a cycle is: the scene of the cycle (the last see that arrived in it, or none,
  with the cycle's sense_body and what was heard in it), the agent's *first* body command sent
  in it (rcssserver executes only the first: a second one is kept with the other commands),
  and the cycle's time;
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

from sequences.case import Case, CaseBase, Episode
from sequences.caselog import ClientRef, is_caselog, read_caselog
from sequences.problem import Action
from sequences.scene import Scene

from ..protocol import (
    BODY_COMMANDS,
    ChangePlayerType,
    Hear,
    Init,
    InitReply,
    PlayerParamMessage,
    PlayerTypeMessage,
    See,
    SenseBody,
    ServerParamMessage,
    play_mode_of,
)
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


def import_trace(path: Path, episode_id: str | None = None) -> tuple[Episode, ImportReport]:
    path = Path(path)
    episode_id = episode_id or path.name.split(".")[0]
    team = side = unum = version = None
    cases: list[Case] = []
    errors = []
    commands = Counter()
    dropped = 0
    # the open cycle
    body = None
    time = 0
    see = None
    hears: list = []
    action = None
    others: list = []
    lines = 0
    play_mode = "before_kick_off"
    game: dict = {
        "server_params": None,
        "player_params": None,
        "player_types": [],
        "change_player_types": [],
    }

    def close():
        nonlocal body, see, hears, action, others
        if body is None:
            return
        act = action if action is not None else Action()
        if others:
            act = attrs.evolve(act, others=tuple(others))
        scene = Scene(
            None if see is None else seen_objects(see),
            body_sense(body),
            tuple(heard(h) for h in hears),
        )
        cases.append(Case(scene, act, time, episode_id, len(cases), play_mode))
        body, see, hears, action, others = None, None, [], None, []

    for line in read_trace(path):
        lines += 1
        if line.error:
            errors.append((line.lineno, line.error))
            continue
        for e in line.events:
            t = type(e)
            if line.direction == "s2c":
                if t is SenseBody:
                    close()
                    body, time = e, e.time
                elif t is See:
                    if body is not None:
                        see = e
                elif t is Hear:
                    mode = play_mode_of(e.message) if e.sender == "referee" else None
                    if mode is not None:
                        play_mode = mode
                    if body is not None:
                        hears.append(e)
                elif t is InitReply:
                    side, unum = e.side, e.unum
                elif t is ServerParamMessage and game["server_params"] is None:
                    game["server_params"] = e.params.as_dict()
                elif t is PlayerParamMessage and game["player_params"] is None:
                    game["player_params"] = e.params.as_dict()
                elif t is PlayerTypeMessage:
                    game["player_types"].append(e.player_type.as_dict())
                elif t is ChangePlayerType:
                    game["change_player_types"].append([e.unum, e.type_id])
            else:
                if t is Init:
                    team, version = e.team, int(e.version)
                    continue
                if t in BODY_COMMANDS:
                    commands[action_of(e).name] += 1
                    if body is None:
                        continue  # before the first cycle (the initial move)
                    if action is None:
                        action = action_of(e)
                        continue
                    dropped += 1
                if body is not None:
                    others.append(other_command(e))
    close()
    has_game = game["server_params"] is not None or game["player_types"]
    episode = Episode(
        episode_id,
        tuple(cases),
        team,
        side,
        unum,
        version,
        str(path),
        json.dumps(game, sort_keys=True) if has_game else None,
    )
    report = ImportReport(
        str(path),
        lines,
        len(cases),
        dict(Counter(c.action.name for c in cases)),
        dict(commands),
        dropped,
        tuple(errors),
    )
    return episode, report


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
        if p.name.endswith(".jsonl") and is_caselog(p):
            eps, rep = import_caselog(p)
            episodes += eps
        else:
            ep, rep = import_trace(p)
            episodes.append(ep)
        reports.append(rep)
    return CaseBase(tuple(episodes)), reports
