"""Who the experts are and how they are shown their sequences: one set of options for
``run``, ``acquire`` and ``experiment`` (:func:`add_expert_arguments`), read into the frozen
:class:`ExpertSettings` the presentation engine takes; and where as-observed experts are
placed."""

from __future__ import annotations

import argparse
import collections

import attrs

from sequences.cases.seqfile import read_headers

__all__ = [
    "DEFAULT_TIMEOUT",
    "ExpertSettings",
    "add_expert_arguments",
    "settings_from_args",
    "with_preset_options",
    "expert_team",
    "sequence_teams",
    "case_base_teams",
    "observed_places",
    "expert_places",
    "demand_of",
    "ExpertPlace",
    "Waiting",
]

#: seconds a presentation may take unless told otherwise (a campaign at the paper's scale
#: with a real-time expert takes hours)
DEFAULT_TIMEOUT = 86400.0


def _env_pairs(value) -> tuple[tuple[str, str], ...]:
    return tuple(sorted(dict(value or {}).items()))


@attrs.frozen
class ExpertSettings:
    """Who the experts are and how they are shown their sequences."""

    expert: str  # a preset (krislet, cmunited, trilearn, helios, stub-*) or a command template
    players: int = attrs.field(default=1)
    team: str = "Expert"
    expert_dir: str | None = None
    cwd: str | None = None
    env: tuple[tuple[str, str], ...] = attrs.field(default=(), converter=_env_pairs)
    clock: str = attrs.field(default="synch", validator=attrs.validators.in_(("synch", "realtime")))
    time_scale: float = 1.0
    timeout: float = DEFAULT_TIMEOUT
    rcss: tuple[str, ...] = attrs.field(default=(), converter=tuple)
    goalie_first: bool = False
    as_observed: bool = False
    restart_between: bool = False
    hold: int = 1  # cycles each problem is shown (the first answer over them after its see)
    relay_say: bool = False
    attempts: int = 3  # presentations of a sequence, the first included
    max_restarts: int = 10  # experts started again after exiting, in all
    #: an expert silent this many cycles in a row while presenting is wedged (ORCA can spin
    #: for good in its stopped-clock arithmetic): stopped, started again, its sequence
    #: presented again (0: never)
    restart_silent: int = 300
    game_logs: bool = True  # the experts' game logs (.rcg) beside the case log
    #: daemons the experts are spread over (None: one a core while there are experts for
    #: them, :func:`~.daemons.daemons_for`)
    daemons: int | None = None

    @players.validator
    def _players(self, _attr, value) -> None:
        if not 1 <= value <= 22:
            raise ValueError("--players must be 1..22")

    def __attrs_post_init__(self) -> None:
        if not 1 <= self.hold <= 100:
            raise ValueError("--hold must be 1..100 cycles")
        if not self.time_scale > 0:
            raise ValueError("--time-scale must be positive")
        if not self.timeout > 0:
            raise ValueError("--timeout must be positive")
        if self.restart_silent < 0:
            raise ValueError("--restart-silent must be 0 or more cycles")
        if self.daemons is not None and not 1 <= self.daemons <= 22:
            raise ValueError("--daemons must be 1..22")

    def public(self) -> dict:
        """What a campaign records of its experts (campaign.json, the report)."""
        return {
            "expert": self.expert,
            "players": self.players,
            "clock": self.clock,
            "time_scale": self.time_scale,
            "restart_between": self.restart_between,
            "as_observed": self.as_observed,
            "daemons": self.daemons,
        }


def add_expert_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the experts and their presentation, one definition for ``run``,
    ``acquire`` and ``experiment``."""
    p.add_argument(
        "--expert",
        required=True,
        help="a preset (krislet, cmunited, trilearn, helios, stub-reactive, stub-memory) or a "
        "command template with {host} {port} {team} {unum} {goalie}",
    )
    p.add_argument("--expert-dir", default=None, help="where the preset's binary is")
    p.add_argument("--cwd", default=None, help="working directory of the experts")
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an environment variable for the experts (repeat for several)",
    )
    p.add_argument("--players", type=int, default=1, help="copies of the expert in one daemon (1..22)")
    p.add_argument(
        "--team",
        default=None,
        help="the experts' team name (default: with --as-observed the observed team's, so "
        "that the scenes' teammates are the expert's; else Expert)",
    )
    p.add_argument("--goalie-first", action="store_true", help="the first expert plays goalie")
    p.add_argument(
        "--as-observed",
        action="store_true",
        help="each expert plays the observed player of a sequence, in the observed game's setup",
    )
    p.add_argument(
        "--restart-between", action="store_true", help="fresh experts before every sequence"
    )
    p.add_argument("--clock", choices=["synch", "realtime"], default="synch")
    p.add_argument("--time-scale", type=float, default=1.0, help="realtime faster than real time")
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT,
        help=f"seconds a presentation may take (default {DEFAULT_TIMEOUT:g})",
    )
    p.add_argument(
        "--hold",
        type=int,
        default=1,
        metavar="K",
        help="show each problem for K cycles and take the first answer over them after its see "
        "(for agents that act on their own timer, as Krislet does: --hold 4)",
    )
    p.add_argument(
        "--relay-say",
        action="store_true",
        help="relay the experts' says to each other by rcssserver's hearing rules",
    )
    p.add_argument(
        "--restart-silent",
        type=int,
        default=300,
        metavar="N",
        help="start an expert again that sent no body command for N cycles in a row while "
        "presenting (wedged), and present its sequence again (default 300; 0: never)",
    )
    p.add_argument(
        "--daemons",
        type=int,
        default=None,
        metavar="K",
        help="spread the experts over K daemon processes, each its share of the sequences "
        "(default: one a core, at most one an expert; run: 1)",
    )
    p.add_argument(
        "--no-game-logs",
        action="store_true",
        help="no game logs (.rcg, one an expert, written by a process beside the daemon)",
    )


def settings_from_args(args, rcss_words: list[str], observed_teams=()) -> ExpertSettings:
    """The settings the options say (the team: :func:`expert_team` of ``--team`` and the
    observed teams); ValueError names the first bad one."""
    from .common import parse_env

    return ExpertSettings(
        expert=args.expert,
        players=args.players,
        team=expert_team(args.team, args.as_observed, observed_teams),
        expert_dir=args.expert_dir,
        cwd=args.cwd,
        env=parse_env(args.env),
        clock=args.clock,
        time_scale=args.time_scale,
        timeout=args.timeout,
        rcss=rcss_words,
        goalie_first=args.goalie_first,
        as_observed=args.as_observed,
        restart_between=args.restart_between,
        hold=args.hold,
        relay_say=args.relay_say,
        game_logs=not args.no_game_logs,
        restart_silent=args.restart_silent,
        daemons=args.daemons,
    )


def with_preset_options(preset, given) -> list[str]:
    """The preset's server options the user did not give otherwise, then the user's."""
    named = {w.lstrip("-").split("=", 1)[0] for w in given}
    return [w for w in preset if w.split("=", 1)[0] not in named] + list(given)


def expert_team(given: str | None, as_observed: bool, observed_teams=()) -> str:
    """The one rule for the experts' team name, in every command: the one given
    (``--team``, even ``Expert``); else, where the experts play the observed players, the
    observed team (the first of ``observed_teams``: the scenes name their teammates by it);
    else ``Expert``."""
    if given:
        return given
    if as_observed:
        team = next((t for t in observed_teams if t), None)
        if team:
            return team
    return "Expert"


def sequence_teams(paths):
    """The observed teams the sequence files' headers name, in order (read lazily)."""
    for path in paths:
        for h in read_headers(path):
            yield h.team


def case_base_teams(cb):
    """The observed teams of a case base's episodes, in order."""
    return (e.team for e in cb.episodes)


@attrs.frozen
class ExpertPlace:
    """Where an expert stands: the side and unum its init is placed at, and whether it is
    started as the goalie (its command line's ``{unum}`` and ``{goalie}``)."""

    side: str
    unum: int
    goalie: bool = False

    @property
    def key(self) -> tuple[str, int]:
        return self.side, self.unum

    def text(self) -> str:
        return f"{self.side}:{self.unum}"


@attrs.frozen
class Waiting:
    """What waits at an observed place, as :func:`~fakeserver.core.admission.next_place`
    reads it: how many sequences, the first one's index, whether its player is a goalie."""

    place: tuple[str, int]
    feeds: int
    first: int
    goalie: bool


def demand_of(headers) -> list[Waiting]:
    """The observed places of sequence headers, with how many sequences each (the order
    first named)."""
    out: dict[tuple[str, int], Waiting] = {}
    for n, h in enumerate(headers):
        if h.unum is None:
            continue
        key = (h.side, h.unum)
        w = out.get(key)
        out[key] = Waiting(key, 1, n, h.goalie) if w is None else attrs.evolve(w, feeds=w.feeds + 1)
    return list(out.values())


def observed_places(paths, players: int, goalie_first: bool) -> list[ExpertPlace]:
    """Where ``players`` experts stand for the sequences of the files ``paths``
    (:func:`expert_places`)."""
    return expert_places([h for p in paths for h in read_headers(p)], players, goalie_first)


def expert_places(headers, players: int, goalie_first: bool) -> list[ExpertPlace]:
    """Where each of ``players`` experts stands as observed: each at an observed place of
    the sequences (by the daemon's own rule, :func:`~fakeserver.core.admission.next_place`:
    every place with sequences gets an expert while there are experts for it, then the
    most sequences for each expert standing there), so that every expert is shown only its
    own place's sequences; with none named, rcssserver's order (the first the goalie with
    ``goalie_first``)."""
    from ..core.admission import next_place

    demand = demand_of(headers)
    if not demand:
        return [ExpertPlace("l", n + 1, goalie_first and n == 0) for n in range(players)]
    standing: collections.Counter = collections.Counter()
    out = []
    for _ in range(players):
        best = next_place(demand, standing)
        standing[best.place] += 1
        out.append(ExpertPlace(*best.place, best.goalie))
    return out
