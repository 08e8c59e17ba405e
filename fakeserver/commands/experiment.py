"""``fakeserver experiment NAME``: the paper's Section 6, one command per experiment, in a
campaign folder (``docs/experiments.md``).

    fakeserver experiment connecting --case-base CB --expert helios --expert-dir DIR -o CAMP/
    fakeserver experiment merge CAMP-1/ CAMP-2/ CAMP-3/ -o CAMP/
    fakeserver experiment report CAMP/

This module is the command line; the campaign folder, its design and its presentation are
:mod:`.campaign`, the folder commands (merge, report, compare) :mod:`.campaign_folders`,
hidden state :mod:`.experiment_hidden`. ``--shard K/N`` takes the K-th of N disjoint parts
of a campaign; ``merge`` joins the parts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import attrs

from .campaign import design_of, run_campaign
from .campaign_folders import compare_command, merge_command, print_summary, report_command
from .common import add_method_arg
from .engine import add_expert_arguments, settings_from_args, sigterm_as_interrupt
from .experiment_hidden import hidden_command
from .experiment_learning import add_learning_parser, learning_command
from .expert_settings import case_base_teams, expert_team

__all__ = ["add_parser", "main", "run_campaign", "design_of"]

#: the subcommands that read campaign folders back (no experts)
FOLDER_COMMANDS = {
    "merge": merge_command,
    "report": report_command,
    "compare": compare_command,
    "hidden-state": hidden_command,
}


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver experiment: {msg}", file=sys.stderr)
    return code


def _campaign_args(p: argparse.ArgumentParser) -> None:
    """The experts' options (one definition, :func:`.engine.add_expert_arguments`) and the
    campaign's own."""
    add_expert_arguments(p)
    p.add_argument(
        "--shard", default=None, metavar="K/N", help="the K-th of N disjoint parts of the campaign"
    )
    p.add_argument("--resume", action="store_true", help="go on in an existing campaign folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--timing",
        choices=["follow", "recorded"],
        default="follow",
        help="real time: follow the expert's commands, or the recorded cycle lengths and "
        "offsets (what fidelity needs for experts on their own timer, docs/experts.md)",
    )
    p.add_argument("-o", "--output", required=True, help="the campaign folder")
    _miss_plots_arg(p)


def _miss_plots_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--miss-plots",
        type=int,
        default=0,
        metavar="N",
        help="pictures of what the expert was shown for the first N trials it answered "
        "otherwise than known (plots/misses/; matplotlib takes seconds a picture; default 0)",
    )


def add_parser(sub) -> None:
    p = sub.add_parser(
        "experiment", help="the paper's experiments, one command each, with a report"
    )
    esub = p.add_subparsers(dest="experiment", required=True)
    _ordering_parser(esub)
    _connecting_parser(esub)
    _mining_parser(esub)
    _depth_parser(esub)
    add_learning_parser(esub, _campaign_args)
    _folder_parsers(esub)


def _ordering_parser(esub) -> None:
    o = esub.add_parser(
        "ordering", help="episodes whole in original and in random order (Table 1, rows 1-2)"
    )
    o.add_argument("--case-base", required=True)
    o.add_argument("--runs", type=int, default=1)
    o.add_argument("--max-cases", type=int, default=None, help="each episode's first N cases only")
    o.add_argument(
        "--stretch",
        type=int,
        nargs=2,
        default=None,
        metavar=("FROM", "TO"),
        help="only the cases of these game times",
    )
    _campaign_args(o)


def _connecting_parser(esub) -> None:
    c = esub.add_parser("connecting", help="gaps bridged by Algorithm 1 or left open (Section 6.2)")
    c.add_argument("--case-base", required=True)
    c.add_argument("--runs", type=int, default=25)
    c.add_argument(
        "--per-run", type=int, default=100, help="sequences a run (each with and without)"
    )
    c.add_argument("--alpha", type=float, default=0.05)
    c.add_argument("--window", type=int, default=20, help="cases ending at the target")
    c.add_argument("--remove", type=int, nargs=2, default=[1, 10], metavar=("MIN", "MAX"))
    c.add_argument("--score", choices=["last", "every"], default="last")
    c.add_argument(
        "--mode",
        choices=["absolute", "relative"],
        default="absolute",
        help="what alpha bounds: a share of each attribute's range, or of its change (docs/connectors.md)",
    )
    c.add_argument(
        "--control",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also each target after its whole window, none removed: the ceiling, and how much "
        "of the gap to it connecting recovers (default on)",
    )
    c.add_argument(
        "--ablate",
        nargs="*",
        default=None,
        metavar="COMPONENT",
        help="also the whole window with one component of the removed cases taken from the jump, "
        "per component (hears body ball players landmarks unseen changes clock, and all; none "
        "named: every one): what each one costs (docs/experiments.md)",
    )
    c.add_argument(
        "--ablate-from",
        choices=["jump", "connector"],
        default=None,
        help="where --ablate takes each component from: the jump (the case before the gap; the "
        "default), or the connecting steps of --method",
    )
    c.add_argument(
        "--last-see",
        action="store_true",
        default=None,
        help="a target without a see of its own whose player's last see was removed is shown "
        "after that see, in its cycle, and the see-less cycles since (with and without): the "
        "connection ends in the see's cycle",
    )
    add_method_arg(c)
    _campaign_args(c)


def _mining_parser(esub) -> None:
    m = esub.add_parser(
        "mining",
        help="rare-action problems of a secondary case base against random ones (Section 6.3)",
    )
    m.add_argument("--case-base", required=True, help="the primary case base")
    m.add_argument("--secondary", required=True)
    m.add_argument("--rare", default="kick")
    m.add_argument("--alpha", type=float, default=0.05)
    m.add_argument("--context", type=int, default=0)
    m.add_argument(
        "--last-see",
        action="store_true",
        default=None,
        help="a case of a cycle without a see (its own has no ball to answer from) is shown "
        "after the see its player last had, in that see's cycle: the connection ends there and "
        "runs on, clock going, to the case",
    )
    m.add_argument(
        "--as-faced",
        action="store_true",
        default=None,
        help="each trial names the secondary player who faced the problem (its unum, side, team "
        "and game), so that --as-observed places the expert there, in that player's role",
    )
    m.add_argument(
        "--own-history",
        action="store_true",
        default=None,
        help="the control of mining: no connection, each problem after its own --context cycles "
        "of the secondary episode, as the player who faced it",
    )
    m.add_argument(
        "--limit", type=int, default=None, help="at most N mined problems (and as many random)"
    )
    add_method_arg(m)
    _campaign_args(m)


def _depth_parser(esub) -> None:
    d = esub.add_parser("depth", help="the target after 0, 1, 2, 4, ... cycles of context")
    d.add_argument("--case-base", required=True)
    d.add_argument("--runs", type=int, default=1)
    d.add_argument("--targets", type=int, default=100)
    d.add_argument("--depths", type=int, nargs="+", default=[0, 1, 2, 4, 8, 16, 32])
    _campaign_args(d)


def _folder_parsers(esub) -> None:
    h = esub.add_parser(
        "hidden-state", help="near-identical problems answered differently (offline)"
    )
    h.add_argument("--case-base", default=None)
    h.add_argument(
        "--answers", nargs="+", default=None, help="campaign folders: their experts' answers"
    )
    h.add_argument("--bound", type=float, default=0.95)
    h.add_argument("--limit", type=int, default=50)
    h.add_argument("--sample", type=int, default=None, help="query N cases drawn at random")
    h.add_argument("--seed", type=int, default=0)
    h.add_argument("-o", "--output", required=True)
    g = esub.add_parser("merge", help="join the shards of a campaign into one report")
    g.add_argument("campaigns", nargs="+")
    g.add_argument("-o", "--output", required=True)
    r = esub.add_parser("report", help="make a campaign's report again from its folder")
    r.add_argument("campaign")
    _miss_plots_arg(r)
    k = esub.add_parser(
        "compare",
        help="campaigns of several experts side by side (the depth curve, one per expert)",
    )
    k.add_argument("campaigns", nargs="+")
    k.add_argument(
        "--label",
        action="append",
        default=[],
        help="a name per campaign, in order (default: its expert)",
    )
    k.add_argument("-o", "--output", required=True)


def main(args, rcss_words: list[str]) -> int:
    from sequences.experiments.designs import parse_shard

    from .common import load_casebase

    if args.experiment in FOLDER_COMMANDS:
        return FOLDER_COMMANDS[args.experiment](args)
    if args.experiment == "learning":
        return learning_command(args, rcss_words)
    try:
        shard = parse_shard(args.shard) if args.shard else None
    except ValueError as exc:
        return _fail(f"--shard: {exc}")
    for key in ("runs", "per_run", "targets", "window"):
        if getattr(args, key, 1) < 1:
            return _fail(f"--{key.replace('_', '-')} must be at least 1")
    if args.miss_plots < 0:
        return _fail("--miss-plots must be 0 or more")
    if getattr(args, "ablate", None) is not None:  # connecting's ablation
        from sequences.experiments.ablation import COMPONENTS, check_components

        named = args.ablate or [*COMPONENTS, "all"]
        try:
            check_components(named)
        except ValueError as exc:
            return _fail(f"--ablate: {exc}")
        if not args.control:
            return _fail("--ablate is measured against the control: it needs --control")
        args.ablate = list(dict.fromkeys(named))
    elif getattr(args, "ablate_from", None) is not None:
        return _fail("--ablate-from says where --ablate takes its components from: give --ablate too")
    alpha = getattr(args, "alpha", None)  # connecting and mining have one
    if alpha is not None and not 0.0 < alpha <= 1.0:
        return _fail("--alpha is a share of each attribute's range, in (0, 1]")
    try:
        expert = settings_from_args(args, rcss_words)
    except ValueError as exc:
        return _fail(str(exc))
    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    secondary = None
    if args.experiment == "mining":
        secondary = load_casebase(args.secondary)
        if secondary is None:
            return 1
    # the observed team's name, where the experts play as observed (a --team given is kept)
    expert = attrs.evolve(expert, team=expert_team(args.team, args.as_observed, case_base_teams(cb)))
    folder = Path(args.output)
    try:
        with sigterm_as_interrupt():
            data = run_campaign(
                design_of(args),
                cb,
                folder,
                expert,
                secondary=secondary,
                shard=shard,
                resume=args.resume,
                miss_plots=args.miss_plots,
            )
    except (RuntimeError, ValueError) as exc:
        return _fail(str(exc), 1)
    except KeyboardInterrupt:
        print(f"fakeserver experiment: stopped; --resume -o {folder} goes on", file=sys.stderr)
        return 130
    print_summary(data, folder)
    return 0
