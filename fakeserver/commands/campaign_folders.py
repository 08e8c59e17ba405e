"""``experiment merge``, ``report`` and ``compare``: campaign folders read back, joined and
set side by side."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sequences.cases.storage import write_output

from .campaign import campaign_parts, previous_presentation, saved_state, score_campaigns
from .campaign_misses import miss_pictures

__all__ = ["merge_command", "report_command", "compare_command", "print_summary"]


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver experiment: {msg}", file=sys.stderr)
    return code


def print_summary(data: dict, folder: Path, out=None) -> None:
    out = sys.stdout if out is None else out
    from .experiment_report import table1_lines

    print("\n".join(table1_lines(data["scores"])), file=out)
    p = data.get("presentation") or {}
    if p.get("problems"):
        print(
            f"{p['problems']} problems presented in {p['seconds']:.1f} s ({p.get('rate', 0):.0f}/s); "
            f"restarts {p['restarts']}, presented again {p.get('presented_again', p.get('represented', 0))}, unanswered {len(p.get('unanswered', []))}",
            file=out,
        )
    from .plots import where

    print(f"report: {folder / 'report.md'} ({where(folder)})", file=out)


def merge_command(args) -> int:
    from .experiment_learning import is_learning, merge_learning
    from .experiment_report import write_report

    folders = [Path(c) for c in args.campaigns]
    states = [saved_state(f) for f in folders]
    if any(is_learning(s) for s in states) and all(s is not None for s in states):
        if not all(is_learning(s) for s in states):
            return _fail("a learning campaign merges only with the shards of its own")
        return merge_learning(folders, Path(args.output))
    designs, shards = [], []
    for f in folders:
        saved = saved_state(f)
        if saved is None:
            return _fail(f"{f} is not a campaign folder (no campaign.json)")
        designs.append(saved["design"])
        shards.append(tuple(saved["shard"]) if saved.get("shard") else None)
    if any(d != designs[0] for d in designs):
        return _fail(
            "the campaigns were designed with different options; only shards of one campaign merge"
        )
    if None in shards:
        return _fail("only shards (--shard K/N) merge")
    n = shards[0][1]
    if any(s[1] != n for s in shards) or len(set(shards)) != len(shards):
        return _fail(
            f"shards must be distinct parts of one split: got {', '.join(f'{k}/{m}' for k, m in shards)}"
        )
    missing = sorted(set(range(1, n + 1)) - {k for k, _n in shards})
    scores, rest = score_campaigns(folders)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    pres = [previous_presentation(f) for f in folders]
    presentation = {
        k: sum(p.get(k, 0) for p in pres)
        for k in ("sequences", "problems", "seconds", "restarts", "silenced", "presented_again")
    }
    presentation["rate"] = (
        presentation["problems"] / presentation["seconds"] if presentation["seconds"] else 0.0
    )
    presentation.update(rest, unfinished=[u for p in pres for u in p.get("unfinished", [])])
    meta = {
        **designs[0],
        "shards": f"{len(shards)} of {n} merged" + (f" (missing {missing})" if missing else ""),
    }
    write_output(
        out / "campaign.json",
        json.dumps(
            {
                "design": designs[0],
                "merged": [str(f.resolve()) for f in folders],
                "shards": [list(s) for s in shards],
            },
            indent=1,
        )
        + "\n"
    )
    write_report(out, scores, meta, presentation)
    print_summary({"scores": scores, "presentation": presentation}, out)
    if missing:
        print(f"fakeserver experiment merge: shards {missing} of {n} are missing", file=sys.stderr)
        return 1
    return 0


def report_command(args) -> int:
    from .experiment_report import write_report

    folder = Path(args.campaign)
    if args.miss_plots < 0:
        return _fail("--miss-plots must be 0 or more")
    saved = saved_state(folder)
    if saved is None:
        return _fail(f"{folder} is not a campaign folder (no campaign.json)")
    from .experiment_learning import is_learning, learning_report

    if is_learning(saved):
        if not (folder / "baseline.json").exists():
            return _fail(f"{folder}: the campaign has not measured its first case base yet (no baseline.json)")
        learning_report(folder)
        print(f"report: {folder / 'report.md'}")
        return 0
    folders = campaign_parts(folder, saved)
    answers: list = []
    scores, rest = score_campaigns(folders, answers)
    pres = {**previous_presentation(folder), **rest}
    misses = miss_pictures(folder, answers, args.miss_plots) if len(folders) == 1 and folders[0] == folder else []
    write_report(
        folder, scores, {**saved["design"], **saved.get("expert", {})}, pres, misses=misses
    )
    print_summary({"scores": scores, "presentation": pres}, folder)
    return 0


def compare_command(args) -> int:
    """Each campaign's figures side by side, one column per campaign; the depth curves in
    one plot."""
    from .experiment_report import label, ordered_keys
    from .plots import NOT_DRAWN, available, depth_plot

    folders = [Path(c) for c in args.campaigns]
    if args.label and len(args.label) != len(folders):
        return _fail("give one --label per campaign, or none")
    names, all_scores = [], []
    for n, f in enumerate(folders):
        saved = saved_state(f)
        if saved is None:
            return _fail(f"{f} is not a campaign folder (no campaign.json)")
        scores, _rest = score_campaigns(campaign_parts(f, saved))
        names.append(args.label[n] if args.label else saved.get("expert", {}).get("expert", f.name))
        all_scores.append(scores)
    out = Path(args.output)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    keys = ordered_keys({k: None for s in all_scores for k in s})
    lines = [
        "# Experts side by side",
        "",
        "Global F over dash, turn and kick (95% CI over runs).",
        "",
        "| condition | " + " | ".join(names) + " |",
        "|" + " --- |" * (len(names) + 1),
    ]
    for k in keys:
        cells = []
        for s in all_scores:
            m = s.get(k, {}).get("paper_f")
            cells.append(
                "-"
                if not m or m["mean"] is None
                else (
                    f"{m['mean']:.3f}"
                    + (f" [{m['low']:.3f}, {m['high']:.3f}]" if m["low"] is not None else "")
                )
            )
        lines.append(f"| {label(k)} | " + " | ".join(cells) + " |")
    curves = []
    for name, s in zip(names, all_scores, strict=True):
        pts = sorted(
            (int(k.split("/d")[1]), v["paper_f"]["mean"], v["paper_f"]["low"], v["paper_f"]["high"])
            for k, v in s.items()
            if k.startswith("depth/")
        )
        if pts:
            curves.append((name, pts))
    if curves and not available():
        lines += ["", NOT_DRAWN]
    elif curves:
        depth_plot(out / "plots" / "depth.png", curves)
        lines += [
            "",
            "![global F against the context before the target, one curve per expert](plots/depth.png)",
        ]
    write_output((out / "compare.md"), "\n".join(lines) + "\n")
    print("\n".join(lines[4:]))
    print(f"comparison: {out / 'compare.md'}")
    return 0
