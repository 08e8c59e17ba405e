"""Who the experts are and how they are shown their sequences: one set of options for
``run``, ``acquire`` and ``experiment`` (:func:`add_expert_arguments`), read into the frozen
:class:`ExpertSettings` the presentation engine takes; and where as-observed experts are
placed."""

from __future__ import annotations

import argparse

import attrs

from sequences.seqfile import read_headers

__all__ = [
    "DEFAULT_TIMEOUT",
    "ExpertSettings",
    "add_expert_arguments",
    "settings_from_args",
    "with_preset_options",
    "observed_team",
    "observed_places",
    "observed_places_of",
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

    def public(self) -> dict:
        """What a campaign records of its experts (campaign.json, the report)."""
        return {
            "expert": self.expert,
            "players": self.players,
            "clock": self.clock,
            "time_scale": self.time_scale,
            "restart_between": self.restart_between,
            "as_observed": self.as_observed,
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
        "--no-game-logs",
        action="store_true",
        help="no game logs (.rcg, one an expert, written by a process beside the daemon)",
    )


def settings_from_args(args, rcss_words: list[str], team_default: str = "Expert") -> ExpertSettings:
    """The settings the options say; ValueError names the first bad one."""
    from .common import parse_env

    return ExpertSettings(
        expert=args.expert,
        players=args.players,
        team=args.team or team_default,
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
    )


def with_preset_options(preset, given) -> list[str]:
    """The preset's server options the user did not give otherwise, then the user's."""
    named = {w.lstrip("-").split("=", 1)[0] for w in given}
    return [w for w in preset if w.split("=", 1)[0] not in named] + list(given)


def observed_team(paths, as_observed: bool) -> str:
    """The first sequence's observed team when the experts play the observed players (the
    scenes name their teammates by it), else ``Expert``."""
    if as_observed:
        for path in paths:
            team = next((h.team for h in read_headers(path) if h.team), None)
            if team:
                return team
    return "Expert"


def observed_places(paths, players: int, goalie_first: bool) -> list[tuple[int, bool]]:
    """(unum, goalie) of the observed players the first ``players`` inits will be placed as
    (the daemon places each init at the observed player of the next queued sequence whose
    place is free), for the experts' command lines; rcssserver's order after those."""
    return observed_places_of([h for p in paths for h in read_headers(p)], players, goalie_first)

def observed_places_of(headers, players: int, goalie_first: bool) -> list[tuple[int, bool]]:
    """:func:`observed_places` of headers already read."""
    places: list[tuple[int, bool]] = []
    seen: set = set()
    for h in headers:
        if h.unum is not None and (h.side, h.unum) not in seen:
            seen.add((h.side, h.unum))
            places.append((h.unum, h.goalie))
    places = places[:players]
    taken = {u for u, _ in places}
    rest = [u for u in range(1, 12) if u not in taken]
    while len(places) < players:
        places.append((rest.pop(0), goalie_first and not places))
    return places
