"""Cases C = (S, A, T), episodes, and case bases (JSON lines, with a numpy cache).

A case is what the expert perceived in one cycle (the scene S), what it did (the body action
A), and when (T, the cycle). Cases are kept in episodes (one player in one game), in order,
so that a case reaches its predecessors.

The case-base file is JSON lines with a versioned header (``docs/casebase.md``)::

    {"kind":"casebase","format":"rcss-fakeserver/casebase","format_version":1,"episodes":2}
    {"kind":"episode","id":"carleton_1","team":"Carleton","side":"l","unum":1,"version":9,"source":"...","cases":6831}
    {"kind":"case","episode":"carleton_1","index":0,"time":0,"see":[...],"body":{...},"hear":[...],"action":{...}}

The other form of a case base is the Arrow store (:mod:`sequences.store.arrow`): columns, mapped
when opened, its cases made only when asked for; :mod:`sequences.store.opening` opens and saves
either form.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import attrs

from .problem import Action
from .scene import Scene
from .seqfile import (
    SequenceFileError,
    Where,
    action_from_json,
    action_to_json,
    body_from_json,
    body_to_json,
    heard_from_json,
    heard_to_json,
    object_from_json,
    object_to_json,
    read_file_text,
    timing_from_json,
    timing_to_json,
)
from .storage import atomic_output

__all__ = ["Case", "Episode", "CaseBase", "CASEBASE_FORMAT", "read_casebase", "write_casebase"]

CASEBASE_FORMAT = "rcss-fakeserver/casebase"
CASEBASE_VERSION = 1


@attrs.frozen
class Case:
    scene: Scene
    action: Action
    time: int
    episode: str = ""
    index: int = 0  # position in its episode
    play_mode: str = "play_on"  # as the agent last heard it from the referee
    #: when in the cycle the see came (ms after the sense_body), where the trace says
    see_offset_ms: float | None = None
    #: the game clock stood still: this cycle has the time of the one before
    clock_stopped: bool = False
    #: how long the cycle lasted (ms from its sense_body to the next), where the trace says
    cycle_ms: float | None = None
    #: when its sense_body came, in ms after the player's init reply, where the trace says
    since_init_ms: float | None = None
    #: when the observed player's first body command of the cycle came, in ms after the
    #: cycle's sense_body, where the trace says (its phase against the server's cycle)
    answer_offset_ms: float | None = None
    #: where the case came from, where it is not its episode's recording (``fakeserver
    #: acquire``: the round, the sequence and the expert that answered)
    source: str | None = None

    @property
    def key(self) -> str:
        return f"{self.episode}:{self.index}"


@attrs.frozen
class Episode:
    id: str
    cases: tuple[Case, ...] = ()
    team: str | None = None
    side: str | None = None
    unum: int | None = None
    version: int | None = None
    source: str | None = None
    #: the observed game's setup, as JSON text: the server parameters and player types the
    #: expert was given and the change_player_type messages it got (an exact replay needs
    #: them); None when unknown
    game: str | None = None

    def predecessors(self, index: int, k: int) -> tuple[Case, ...]:
        """The ``k`` cases before case ``index`` (fewer at the episode's start)."""
        return self.cases[max(0, index - k) : index]


@attrs.frozen
class CaseBase:
    episodes: tuple[Episode, ...] = ()

    @property
    def cases(self) -> tuple[Case, ...]:
        return tuple(c for e in self.episodes for c in e.cases)

    def __len__(self) -> int:
        return sum(len(e.cases) for e in self.episodes)

    def episode(self, episode_id: str) -> Episode:
        for e in self.episodes:
            if e.id == episode_id:
                return e
        raise KeyError(
            f"no episode {episode_id!r} (have: {', '.join(e.id for e in self.episodes)})"
        )

    def action_counts(self) -> Counter:
        return self.field_counts("action.name")

    def field_counts(self, field: str) -> Counter:
        """How often each value of ``field`` (``action.name``, ``body.view_width``,
        ``play_mode``...) occurs: from the columns of a stored case base, without making
        its cases."""
        out: Counter = Counter()
        top, _, sub = field.partition(".")
        for e in self.episodes:
            column = getattr(e.cases, "column", None)
            if column is not None:
                import pyarrow.compute as pc  # a stored case base: pyarrow is loaded already

                col = column(top)
                if sub:
                    col = pc.struct_field(col, sub)
                for item in pc.value_counts(col).to_pylist():
                    out[item["values"]] += item["counts"]
                continue
            for c in e.cases:
                v = c.scene.body if top == "body" else getattr(c, top)
                out[getattr(v, sub) if sub else v] += 1
        return out

    def own_team(self, case: Case) -> str | None:
        return self.episode(case.episode).team


def case_to_json(c: Case) -> dict:
    out: dict = {
        "kind": "case",
        "episode": c.episode,
        "index": c.index,
        "time": c.time,
        "play_mode": c.play_mode,
    }
    out["see"] = None if c.scene.objects is None else [object_to_json(o) for o in c.scene.objects]
    out["body"] = body_to_json(c.scene.body)
    if c.scene.heard:
        out["hear"] = [heard_to_json(h) for h in c.scene.heard]
    out["action"] = action_to_json(c.action)
    out.update(timing_to_json(c))
    if c.source is not None:
        out["source"] = c.source
    return out


def case_from_json(obj, where: Where, episode: str, index: int) -> Case:
    field = f"cases[{index}]"
    obj = where.mapping(obj, field)
    if obj.get("episode") != episode:
        where.fail(
            f"{field}.episode",
            f"expected {json.dumps(episode)}, got {json.dumps(obj.get('episode'))}",
        )
    if obj.get("index") != index:
        where.fail(f"{field}.index", f"expected {index}, got {json.dumps(obj.get('index'))}")
    see = obj.get("see")
    if see is not None and not isinstance(see, list):
        where.fail(f"{field}.see", "expected a list or null")
    objects = (
        None
        if see is None
        else tuple(object_from_json(o, where, f"{field}.see[{i}]") for i, o in enumerate(see))
    )
    hear = obj.get("hear") or []
    scene = Scene(
        objects,
        body_from_json(obj.get("body", {}), where, f"{field}.body"),
        tuple(heard_from_json(h, where, f"{field}.hear[{i}]") for i, h in enumerate(hear)),
    )
    if "action" not in obj:
        where.fail(f"{field}.action", "missing")
    return Case(
        scene,
        action_from_json(obj["action"], where, f"{field}.action"),
        where.integer(obj, "time", field),
        episode,
        index,
        where.string(obj, "play_mode", field, optional=True, default="play_on"),
        **timing_from_json(obj, where, field),
        source=where.string(obj, "source", field, optional=True, default=None),
    )


def episode_fields(e: Episode) -> dict:
    """An episode's own fields (not its cases, not its game), as both forms write them."""
    return {"id": e.id, "team": e.team, "side": e.side, "unum": e.unum, "version": e.version, "source": e.source}


def write_casebase(path: Path, cb: CaseBase) -> None:

    path = Path(path)
    with atomic_output(path) as fh:  # whole or not at all: the old file, or none, on a failure
        fh.write(
            json.dumps(
                {
                    "kind": "casebase",
                    "format": CASEBASE_FORMAT,
                    "format_version": CASEBASE_VERSION,
                    "episodes": len(cb.episodes),
                }
            )
            + "\n"
        )
        for e in cb.episodes:
            head = {"kind": "episode", **episode_fields(e), "cases": len(e.cases)}
            if e.game is not None:
                head["game"] = json.loads(e.game)
            fh.write(json.dumps(head, separators=(",", ":")) + "\n")
            for c in e.cases:
                fh.write(json.dumps(case_to_json(c), separators=(",", ":")) + "\n")


def read_casebase(path: Path) -> CaseBase:
    path = Path(path)
    name = str(path)
    lines = read_file_text(path).splitlines()  # gzip or not
    if not lines:
        raise SequenceFileError(name, 1, "header", "empty file")
    episodes: list[Episode] = []
    current: dict | None = None
    cases: list[Case] = []

    def close():
        if current is not None:
            if current["cases"] is not None and current["cases"] != len(cases):
                raise SequenceFileError(
                    name,
                    current["line"],
                    "episode.cases",
                    f"says {current['cases']} cases, the file has {len(cases)}",
                )
            episodes.append(
                Episode(
                    current["id"],
                    tuple(cases),
                    current["team"],
                    current["side"],
                    current["unum"],
                    current["version"],
                    current["source"],
                    current["game"],
                )
            )

    for lineno, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        where = Where(name, lineno)
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError as exc:
            where.fail("line", f"not JSON: {exc.msg} at column {exc.colno}")
        if lineno == 1:
            if (
                not isinstance(obj, dict)
                or obj.get("kind") != "casebase"
                or obj.get("format") != CASEBASE_FORMAT
            ):
                where.fail("header", f"not a case base: expected a {CASEBASE_FORMAT} header line")
            if obj.get("format_version") != CASEBASE_VERSION:
                where.fail("header.format_version", f"this reader knows version {CASEBASE_VERSION}")
            continue
        kind = obj.get("kind") if isinstance(obj, dict) else None
        if kind == "episode":
            close()
            current = {
                "id": where.string(obj, "id", "episode"),
                "team": where.string(obj, "team", "episode", optional=True),
                "side": where.string(obj, "side", "episode", optional=True),
                "unum": where.integer(obj, "unum", "episode", optional=True),
                "version": where.integer(obj, "version", "episode", optional=True),
                "source": where.string(obj, "source", "episode", optional=True),
                "cases": where.integer(obj, "cases", "episode", optional=True),
                "game": None
                if obj.get("game") is None
                else json.dumps(obj["game"], sort_keys=True),
                "line": lineno,
            }
            cases = []
        elif kind == "case":
            if current is None:
                where.fail("case", "a case before any episode line")
            cases.append(case_from_json(obj, where, current["id"], len(cases)))
        else:
            where.fail("kind", f'expected "episode" or "case", got {json.dumps(kind)}')
    close()
    return CaseBase(tuple(episodes))
