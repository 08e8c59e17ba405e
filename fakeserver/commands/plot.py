"""``fakeserver plot``: what an expert is shown, drawn on the field (matplotlib, PNG or SVG).

    fakeserver plot SEQUENCES.jsonl [--sequence ID] -o seq.png     a sequence: path, strip, similarity
    fakeserver plot SEQUENCES.jsonl --sequence ID --step K -o p.svg  one problem of it
    fakeserver plot --case-base CB --case EPISODE:INDEX -o case.png   a case

Each problem is localised from its flags as an agent would (:mod:`sequences.connecting.world`): the
observer is drawn at that pose with its body direction and view cone; the ball and players
where the scene puts them (teammates blue, opponents red, unknown grey); every seen flag
where the pose puts it, joined to where the field has it: a see rcssserver could send shows
no such gap, a connecting problem of Algorithm 1 often does. For a sequence: the observer's
path over the steps (context grey, connecting orange, target green), a strip of small
fields, and each step's similarity to the target.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

__all__ = ["add_parser", "main", "draw_problem", "plot_sequence", "plot_problem", "plot_show"]

ROLE_COLOUR = {"context": "0.5", "connecting": "tab:orange", "target": "tab:green"}


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="a problem or a sequence drawn on the field (PNG, SVG)")
    p.add_argument("sequences", nargs="?", default=None, help="a sequence file")
    p.add_argument("--sequence", default=None, help="the sequence's id (default: the first)")
    p.add_argument("--step", type=int, default=None, help="one problem of the sequence (0-based)")
    p.add_argument("--case-base", default=None)
    p.add_argument("--case", default=None, metavar="EPISODE:INDEX")
    p.add_argument("--team", default=None, help="the observer's team (default: the sequence's)")
    p.add_argument("--strip", type=int, default=12, help="small fields in a sequence's strip")
    p.add_argument("--rcg", default=None, help="a game log (.rcg, text): draw one of its shows")
    p.add_argument("--time", type=int, default=None, help="--rcg: the show at this time (default the last)")
    p.add_argument("-o", "--output", required=True, help="a .png or .svg file")


def _field(ax) -> None:
    from matplotlib.patches import Arc, Circle, Rectangle

    from sequences.cases.field import (
        GOAL_WIDTH,
        LANDMARK_XY,
        PENALTY_AREA_LENGTH,
        PENALTY_AREA_WIDTH,
    )

    hl, hw = 52.5, 34.0
    ax.add_patch(Rectangle((-hl - 6, -hw - 6), 2 * hl + 12, 2 * hw + 12, color="#e9f5e9", zorder=0))
    ax.add_patch(Rectangle((-hl, -hw), 2 * hl, 2 * hw, fill=False, color="0.6", lw=1))
    ax.plot([0, 0], [-hw, hw], color="0.6", lw=1)
    ax.add_patch(Circle((0, 0), 9.15, fill=False, color="0.6", lw=1))
    for s in (-1, 1):
        ax.add_patch(
            Rectangle(
                (s * hl - (PENALTY_AREA_LENGTH if s > 0 else 0), -PENALTY_AREA_WIDTH / 2),
                PENALTY_AREA_LENGTH,
                PENALTY_AREA_WIDTH,
                fill=False,
                color="0.6",
                lw=1,
            )
        )
        ax.plot([s * hl, s * hl], [-GOAL_WIDTH / 2, GOAL_WIDTH / 2], color="0.2", lw=3)
        ax.add_patch(
            Arc(
                (s * (hl - 11), 0),
                18.3,
                18.3,
                theta1=127 if s > 0 else -53,
                theta2=233 if s > 0 else 53,
                color="0.6",
                lw=1,
            )
        )
    ax.scatter(LANDMARK_XY[:, 0], LANDMARK_XY[:, 1], s=6, color="0.55", marker="s", zorder=1)
    ax.set_xlim(-hl - 6, hl + 6)
    ax.set_ylim(hw + 6, -hw - 6)  # rcssserver's y points down the screen
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_problem(ax, problem, team: str | None = None, detail: bool = True):
    """One problem on ``ax``: observer, cone, flags (seen against true), ball, players; the
    pose (None when the problem cannot be localised: then only a note)."""
    from fakeserver.bridge.world import guess_synch_see
    from sequences.cases.field import visible_angle
    from sequences.connecting.world import landmark_xy, localise, world_of

    _field(ax)
    scene = problem.scene
    pose = localise(scene) if scene.objects else None
    if pose is None:
        ax.text(
            0,
            0,
            "no see, or too few flags\nto place the observer",
            ha="center",
            va="center",
            fontsize=8,
        )
        return None
    from matplotlib.patches import Wedge

    half = visible_angle(scene.body.view_width, guess_synch_see(scene)) / 2
    ax.add_patch(
        Wedge(
            (pose.x, pose.y),
            40 if detail else 25,
            pose.head - half,
            pose.head + half,
            color="gold",
            alpha=0.25,
            zorder=1,
        )
    )
    colour = ROLE_COLOUR.get(problem.role, "k")
    ax.scatter([pose.x], [pose.y], s=60 if detail else 25, color=colour, edgecolor="k", zorder=4)
    ax.plot(
        [pose.x, pose.x + 3 * math.cos(math.radians(pose.body))],
        [pose.y, pose.y + 3 * math.sin(math.radians(pose.body))],
        color="k",
        lw=1.5,
        zorder=5,
    )
    for o in scene.objects:
        xy = landmark_xy(o)
        if xy is None or o.dist is None:
            continue
        a = math.radians(pose.head + o.dir)
        sx, sy = pose.x + o.dist * math.cos(a), pose.y + o.dist * math.sin(a)
        ax.plot([xy[0], sx], [xy[1], sy], color="tab:red", lw=0.8, alpha=0.8, zorder=2)
        ax.scatter(
            [sx], [sy], s=14 if detail else 6, facecolor="none", edgecolor="tab:purple", zorder=3
        )
    world = world_of(scene, pose)
    for o, (x, y) in zip(world.objects, world.xy, strict=True):
        if o.kind == "ball":
            ax.scatter([x], [y], s=30 if detail else 12, color="white", edgecolor="k", zorder=6)
        else:
            c = (
                "0.5"
                if o.team is None or team is None
                else ("tab:blue" if o.team == team else "tab:red")
            )
            ax.scatter([x], [y], s=40 if detail else 14, color=c, edgecolor="k", zorder=6)
            if detail and o.unum is not None:
                ax.text(x + 1.2, y, str(o.unum), fontsize=6, zorder=7)
    return pose


def plot_problem(path, problem, team: str | None = None, title: str = "") -> None:
    from .plots import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.6), dpi=110)
    pose = draw_problem(ax, problem, team)
    where = (
        ""
        if pose is None
        else f"  observer at ({pose.x:.1f}, {pose.y:.1f}), body {pose.body:.0f} deg"
    )
    ax.set_title(f"{title} {problem.role}, time {problem.time}{where}".strip(), fontsize=9)
    _legend(ax)
    save(plt, fig, path)


def plot_show(path, records, time: int | None = None, title: str = "") -> int:
    """A game log's show drawn on the field (the last at ``time``, or the last of all), with
    the message lines of its cycle under it; the time drawn."""
    from .plots import pyplot, save

    shows = [r for r in records if r.kind == "show" and (time is None or r.time == time)]
    if not shows:
        raise ValueError(f"no show at time {time}" if time is not None else "no show in it")
    show = shows[-1].show
    teams = next((r.fields for r in reversed(records) if r.kind == "team" and r.time <= show.time), ())
    msgs = [r.fields[1] for r in records if r.kind == "msg" and r.time == show.time]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.6), dpi=110)
    _field(ax)
    for side, color in (("l", "#1f77b4"), ("r", "#d62728")):
        ps = [p for p in show.players if p.side == side and p.state & 1]
        ax.scatter([p.x for p in ps], [p.y for p in ps], s=60, color=color, zorder=3,
                   label=f"{side}: {teams[0 if side == 'l' else 1] if teams else side}")  # fmt: skip
        for p in ps:
            a = math.radians(p.body)
            ax.plot([p.x, p.x + 2 * math.cos(a)], [p.y, p.y + 2 * math.sin(a)], color=color, lw=1.2)
            ax.annotate(str(p.unum), (p.x, p.y), xytext=(4, 4), textcoords="offset points", fontsize=7)
    ax.scatter([show.ball.x], [show.ball.y], s=25, color="white", edgecolor="black", zorder=4, label="ball")
    ax.set_title((f"{title} time {show.time}" + ("\n" + "\n".join(msgs) if msgs else "")).strip(), fontsize=8)
    ax.legend(loc="lower right", fontsize=7)
    save(plt, fig, path)
    return show.time


def _legend(ax) -> None:
    from matplotlib.lines import Line2D

    handles = [
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            color="tab:green",
            markeredgecolor="k",
            label="observer (target)",
        ),
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            color="tab:orange",
            markeredgecolor="k",
            label="observer (connecting)",
        ),
        Line2D(
            [],
            [],
            marker="o",
            ls="",
            markerfacecolor="none",
            color="tab:purple",
            label="a flag where it is seen",
        ),
        Line2D([], [], color="tab:red", label="... from where it stands"),
        Line2D([], [], marker="o", ls="", color="white", markeredgecolor="k", label="ball"),
        Line2D([], [], marker="o", ls="", color="tab:blue", markeredgecolor="k", label="teammate"),
        Line2D([], [], marker="o", ls="", color="tab:red", markeredgecolor="k", label="opponent"),
    ]
    ax.legend(handles=handles, loc="lower left", fontsize=6, framealpha=0.8, ncol=2)


def plot_sequence(path, seq, team: str | None = None, strip: int = 12) -> dict:
    """A sequence: the path of the observer over the field, a strip of small fields, and the
    similarity of each step to the target. Returns what it measured."""
    from sequences.connecting.world import localise
    from sequences.store.similarity import similarity

    from .plots import pyplot, save

    plt = pyplot()
    problems = list(seq.problems)
    team = team or seq.header.team
    target = next((p for p in reversed(problems) if p.role == "target"), problems[-1])
    sims = [similarity(p.scene, target.scene, team, team) for p in problems]
    poses = [localise(p.scene) if p.scene.objects else None for p in problems]
    n_strip = min(strip, len(problems))
    picks = sorted({round(k * (len(problems) - 1) / max(1, n_strip - 1)) for k in range(n_strip)})
    cols = min(6, len(picks))
    rows = math.ceil(len(picks) / cols)
    fig = plt.figure(figsize=(12, 6.5 + 1.6 * rows), dpi=100)
    grid = fig.add_gridspec(2 + rows, cols, height_ratios=[4.2, 1.6, *([1.6] * rows)])
    ax = fig.add_subplot(grid[0, :])
    draw_problem(ax, target, team)
    pts = [(p.x, p.y, problems[k].role) for k, p in enumerate(poses) if p is not None]
    if pts:
        ax.plot(
            [x for x, _y, _r in pts],
            [y for _x, y, _r in pts],
            color="k",
            lw=0.8,
            alpha=0.6,
            zorder=3,
        )
        for x, y, role in pts:
            ax.scatter([x], [y], s=12, color=ROLE_COLOUR.get(role, "k"), zorder=4)
    ax.set_title(
        f"{seq.id}: {len(problems)} problems, the target drawn, the observer's path", fontsize=9
    )
    _legend(ax)
    sx = fig.add_subplot(grid[1, :])
    sx.plot(range(len(sims)), sims, color="k", lw=1)
    for k, p in enumerate(problems):
        sx.scatter([k], [sims[k]], s=10, color=ROLE_COLOUR.get(p.role, "k"), zorder=3)
    sx.set_ylabel("similarity\nto the target", fontsize=8)
    sx.set_xlabel("step", fontsize=8)
    sx.xaxis.get_major_locator().set_params(integer=True)
    sx.set_ylim(0, 1.05)
    sx.grid(alpha=0.3)
    for j, k in enumerate(picks):
        a = fig.add_subplot(grid[2 + j // cols, j % cols])
        draw_problem(a, problems[k], team, detail=False)
        a.set_title(
            f"{k}: {problems[k].role}", fontsize=7, color=ROLE_COLOUR.get(problems[k].role, "k")
        )
    save(plt, fig, path)
    return {
        "problems": len(problems),
        "localised": sum(p is not None for p in poses),
        "similarity": sims,
    }


def _plot_rcg(args, out: Path) -> int:
    from sequences.cases.textfiles import SequenceFileError, read_file_text

    from ..protocol.rcg import RcgError, read_rcg

    try:
        records = read_rcg(read_file_text(args.rcg), args.rcg)
    except (SequenceFileError, RcgError) as exc:  # each names the file (and line) itself
        print(f"fakeserver plot: {exc}", file=sys.stderr)
        return 1
    try:
        drawn = plot_show(out, records, args.time, Path(args.rcg).name)
    except ValueError as exc:  # no such show
        print(f"fakeserver plot: {args.rcg}: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out} (time {drawn})")
    return 0


def main(args, rcss_words: list[str]) -> int:
    from sequences.cases.seqfile import SequenceFileError, read_sequences

    from .common import load_casebase
    from .plots import refused

    if refused("plot"):
        return 2
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".svg"):
        print(f"fakeserver plot: -o wants a .png or .svg file, got {out}", file=sys.stderr)
        return 2
    if args.rcg is not None:
        return _plot_rcg(args, out)
    if args.case is not None:
        if args.case_base is None:
            print("fakeserver plot: --case needs --case-base", file=sys.stderr)
            return 2
        cb = load_casebase(args.case_base)
        if cb is None:
            return 1
        episode, _, index = args.case.rpartition(":")
        try:
            e = cb.episode(episode)
            case = e.cases[int(index)]
        except (KeyError, ValueError, IndexError):
            print(f"fakeserver plot: no case {args.case!r} in {args.case_base}", file=sys.stderr)
            return 1
        from sequences.connecting.build import case_problem

        plot_problem(
            out, case_problem(case), args.team or e.team, f"{case.key}, {case.action.name}:"
        )
        print(f"wrote {out}")
        return 0
    if args.sequences is None:
        print("fakeserver plot: give a sequence file, or --case-base and --case", file=sys.stderr)
        return 2
    try:
        seqs = read_sequences(args.sequences, compact=True)
    except SequenceFileError as exc:
        print(f"fakeserver plot: {exc}", file=sys.stderr)
        return 1
    seq = next((s for s in seqs if args.sequence in (None, s.id)), None)
    if seq is None:
        print(
            f"fakeserver plot: no sequence {args.sequence!r} in {args.sequences}", file=sys.stderr
        )
        return 1
    if args.step is not None:
        if not 0 <= args.step < len(seq):
            print(
                f"fakeserver plot: --step must be 0..{len(seq) - 1} for {seq.id}", file=sys.stderr
            )
            return 2
        plot_problem(
            out,
            seq.problems[args.step],
            args.team or seq.header.team,
            f"{seq.id} step {args.step}:",
        )
    else:
        plot_sequence(out, seq, args.team, args.strip)
    print(f"wrote {out}")
    return 0
