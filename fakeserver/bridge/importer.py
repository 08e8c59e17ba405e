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
from sequences.problem import Action
from sequences.scene import Scene
from sequences.seqfile import SequenceFileError, _Where, action_from_json, problem_from_json

from ..protocol import (
    BODY_COMMANDS,
    Catch,
    ChangePlayerType,
    Dash,
    Hear,
    Init,
    InitReply,
    Kick,
    LongKick,
    Move,
    PlayerParamMessage,
    PlayerTypeMessage,
    See,
    SenseBody,
    ServerParamMessage,
    Tackle,
    Turn,
    format_command,
    play_mode_of,
)
from .render import body_sense, heard, seen_objects
from .trace import read_trace

__all__ = ["ImportReport", "import_trace", "import_caselog", "command_action"]


@attrs.frozen
class ImportReport:
    source: str
    lines: int
    cases: int
    actions: dict  # body action -> count of cases
    commands: dict  # every body command in the trace -> count
    dropped_second_commands: int  # body commands that were not their cycle's first
    errors: tuple  # (line, message)


def command_action(cmd) -> Action:
    """A body command as the case's action."""
    t = type(cmd)
    if t is Dash:
        if cmd.power is not None:
            args = (cmd.power,) if cmd.direction is None else (cmd.power, cmd.direction)
        else:
            legs = cmd.left or cmd.right or (0.0, 0.0)
            args = tuple(legs)
        return Action("dash", tuple(float(a) for a in args))
    if t is Turn:
        return Action("turn", (cmd.moment,))
    if t is Kick or t is LongKick:
        return Action("kick", (cmd.power, cmd.direction))
    if t is Catch:
        return Action("catch", (cmd.direction,))
    if t is Move:
        return Action("move", (cmd.x, cmd.y))
    if t is Tackle:
        return Action("tackle", (cmd.power,))
    raise ValueError(f"not a body command: {cmd!r}")


def _other(cmd) -> tuple[str, tuple]:
    text = format_command(cmd)[1:-1]
    name, _, rest = text.partition(" ")
    return name, tuple(rest.split()) if rest else ()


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
                    commands[command_action(e).name] += 1
                    if body is None:
                        continue  # before the first cycle (the initial move)
                    if action is None:
                        action = command_action(e)
                        continue
                    dropped += 1
                if body is not None:
                    others.append(_other(e))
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
    """The daemon's case log: one case per record, an episode per (client, sequence)."""
    path = Path(path)
    name = str(path)
    episodes: dict[tuple, list] = {}
    meta: dict[tuple, dict] = {}
    errors = []
    lines = 0
    with path.open(encoding="utf-8") as fh:
        for lineno, raw in enumerate(fh, 1):
            lines += 1
            if not raw.strip():
                continue
            where = _Where(name, lineno)
            try:
                rec = json.loads(raw)
                if rec.get("kind") != "case":
                    continue
                client = rec["client"]
                key = (client["team"], client["unum"], rec["sequence"], rec.get("feed", 0))
                problem = problem_from_json(rec["problem"], where, rec["problem"]["step"])
                action = action_from_json(rec["action"], where, "action")
            except (ValueError, KeyError, TypeError) as exc:
                msg = (
                    str(exc)
                    if isinstance(exc, SequenceFileError)
                    else f"{name}:{lineno}: bad case record: {exc!r}"
                )
                errors.append((lineno, msg))
                continue
            eid = f"{key[0]}_{key[1]}_{key[2]}_{key[3]}"
            lst = episodes.setdefault(key, [])
            meta.setdefault(
                key,
                {
                    "team": client["team"],
                    "side": client.get("side"),
                    "unum": client["unum"],
                    "version": client.get("version"),
                },
            )
            lst.append(Case(problem.scene, action, problem.time, eid, len(lst), problem.play_mode))
    out = []
    for key, cases in episodes.items():
        m = meta[key]
        eid = f"{key[0]}_{key[1]}_{key[2]}_{key[3]}"
        out.append(Episode(eid, tuple(cases), m["team"], m["side"], m["unum"], m["version"], name))
    total = [c for e in out for c in e.cases]
    report = ImportReport(
        name, lines, len(total), dict(Counter(c.action.name for c in total)), {}, 0, tuple(errors)
    )
    return out, report


def import_any(paths: list[Path]) -> tuple[CaseBase, list[ImportReport]]:
    episodes = []
    reports = []
    for p in paths:
        p = Path(p)
        if _is_caselog(p):
            eps, rep = import_caselog(p)
            episodes += eps
        else:
            ep, rep = import_trace(p)
            episodes.append(ep)
        reports.append(rep)
    return CaseBase(tuple(episodes)), reports


def _is_caselog(path: Path) -> bool:
    if not path.name.endswith(".jsonl"):
        return False
    with path.open(encoding="utf-8", errors="replace") as fh:
        first = fh.readline()
    try:
        return json.loads(first).get("kind") in ("case", "sequence_end")
    except (ValueError, AttributeError):
        return False
