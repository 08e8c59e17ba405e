"""``fakeserver sequence``: a stretch of an observed episode as a sequence with known answers."""

from __future__ import annotations

import sys

from ..bridge.connecting import connector_for
from ..core.options import OptionError, parse_rcss_options
from .common import add_method_arg, count_arg, load_casebase

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sequence",
        help="a stretch of an observed episode as a sequence with known answers",
        description="A stretch of an observed episode as a sequence with known answers. "
        "rcssserver-style words (server::kick_off_wait=20 player::allow_mult_default_type=true) "
        "supply game parameters the trace could not carry (a v7 trace's positional messages "
        "lack many): they go into the sequence's game setup.",
    )
    p.add_argument("--case-base", required=True)
    p.add_argument("--episode", required=True)
    p.add_argument(
        "--from", dest="t_from", type=int, default=None, help="first time (default: the first)"
    )
    p.add_argument(
        "--to", dest="t_to", type=int, default=None, help="last time (default: the last)"
    )
    p.add_argument("--order", choices=["original", "random", "reverse"], default="original")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--cut", type=int, default=0, help="cut K cases out of every --every (default 2K)"
    )
    p.add_argument("--every", type=int, default=None)
    p.add_argument("--connect", action="store_true", help="bridge the cut gaps with connectors")
    p.add_argument("--alpha", type=float, default=0.05)
    add_method_arg(p)
    p.add_argument("--timing", choices=["follow", "recorded"], default="follow")
    p.add_argument(
        "--context",
        type=_context,
        default=0,
        help="cases before --from as warm-up (not scored); 'all': every case of the episode "
        "before it, the expert's whole history (world-model agents need it to reach the "
        "observed player's state)",
    )
    p.add_argument("--id", default=None)
    p.add_argument("-o", "--output", required=True)


def _context(text: str) -> int:
    if text == "all":
        return 10**9  # every case before the stretch
    return count_arg(text, "a number of cases or 'all'")


def main(args, rcss_words: list[str]) -> int:
    import attrs

    from sequences.cases.seqfile import write_sequences
    from sequences.connecting.build import episode_stretch

    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    try:
        cases = cb.episode(args.episode).cases
        t_from = args.t_from if args.t_from is not None else min((c.time for c in cases), default=0)
        t_to = args.t_to if args.t_to is not None else max((c.time for c in cases), default=0)
        seq = episode_stretch(
            cb,
            args.episode,
            t_from,
            t_to,
            args.order,
            args.seed,
            args.cut,
            args.every,
            args.connect,
            args.alpha,
            args.id,
            args.context,
            connector=connector_for(args.method, cb, args.loop_target, args.loop_pull),
        )
    except (KeyError, ValueError) as exc:
        print(f"fakeserver sequence: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 1
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, timing=args.timing))
    if rcss_words:
        try:
            seq = supply_game(seq, rcss_words)
        except (OptionError, ValueError) as exc:
            print(f"fakeserver sequence: {exc}", file=sys.stderr)
            return 2
    write_sequences(args.output, [seq])
    for line in describe_game(seq):
        print(line)
    roles = {}
    for p in seq.problems:
        roles[p.role] = roles.get(p.role, 0) + 1
    print(
        f"wrote {args.output}: {seq.id}, {len(seq)} problems ({', '.join(f'{k} {v}' for k, v in roles.items())})"
    )
    return 0


def supply_game(seq, rcss_words: list[str]):
    """The sequence with ``rcss_words`` (``server::NAME=VALUE``...) in its game setup, named
    in ``supplied``."""
    import attrs

    options = parse_rcss_options(rcss_words)
    given = options.given_values()
    extra = dict(seq.header.extra)
    game = dict(extra.get("game") or {})
    for module in ("server", "player"):
        if given[module]:
            game[f"{module}_params"] = {**(game.get(f"{module}_params") or {}), **given[module]}
    game["supplied"] = sorted({*game.get("supplied", ()), *options.given})
    extra["game"] = game
    return attrs.evolve(seq, header=attrs.evolve(seq.header, extra=tuple(extra.items())))


def describe_game(seq) -> list[str]:
    """What the sequence's game setup holds and what it leaves to the server presenting it."""
    from ..protocol import PlayerParams, ServerParams

    game = dict(seq.header.extra).get("game")
    if not game:
        return ["no game setup in the episode: the expert gets the server's own parameters"]
    lines = []
    for module, kind in (("server", ServerParams), ("player", PlayerParams)):
        have = game.get(f"{module}_params") or {}
        missing = [n for n in kind.SPECS if n not in have]
        if missing:
            lines.append(
                f"game setup: {len(have)} of {len(kind.SPECS)} {module} parameters from the "
                f"trace{' and the command line' if game.get('supplied') else ''}; the other "
                f"{len(missing)} are assumed: the presenting server's own (its {module}::NAME=VALUE "
                f"options, else rcssserver 19's defaults), e.g. {', '.join(missing[:4])}"
            )
    if game.get("supplied"):
        lines.append(f"supplied here: {', '.join(game['supplied'])}")
    return lines
