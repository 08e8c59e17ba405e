"""A campaign's report: ``report.md`` for people, ``report.json`` for machines, and PNG plots
linked from the markdown (``fakeserver experiment``; ``docs/experiments.md``)."""

from __future__ import annotations

import json
from pathlib import Path

from sequences.cases.storage import write_output
from sequences.experiments.ablation import CONDITIONS as ABLATED
from sequences.experiments.designs import PAPER_MINING, PAPER_TABLE1

__all__ = ["write_report", "table1_lines", "ordered_keys"]

_ORDER = [
    "ordering/original",
    "ordering/random",
    "connecting/with",
    "connecting/without",
    "connecting/whole",
    "mining/mined",
    "mining/random",
]
_LABEL = {
    "ordering/original": "original order",
    "ordering/random": "random order",
    "connecting/with": "with connecting",
    "connecting/without": "without connecting",
    "connecting/whole": "none removed (control)",
    "mining/mined": "mined (rare action)",
    "mining/random": "drawn at random",
}


def ordered_keys(scores: dict) -> list[str]:
    def rank(k: str):
        if k in _ORDER:
            return (0, _ORDER.index(k), 0)
        exp, _, cond = k.partition("/")
        if exp == "connecting" and cond in ABLATED:
            return (0, len(_ORDER), ABLATED.index(cond))
        if exp == "depth" and cond[1:].isdigit():
            return (1, 0, int(cond[1:]))
        return (2, 0, k)

    return sorted(scores, key=rank)


def label(key: str) -> str:
    if key in _LABEL:
        return _LABEL[key]
    exp, _, cond = key.partition("/")
    if exp == "depth":
        return f"context {cond[1:]}"
    if exp == "connecting" and cond in ABLATED:
        part = cond.removeprefix("ablate-")
        return "ablated: every component" if part == "all" else f"ablated: {part}"
    return key


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def _ci(m: dict) -> str:
    if m["mean"] is None:
        return "-"
    if m["low"] is None:
        return f"{m['mean']:.3f}"
    return f"{m['mean']:.3f} [{m['low']:.3f}, {m['high']:.3f}]"


def table1_lines(scores: dict) -> list[str]:
    """The first table: each condition's global F beside the paper's Table 1."""
    lines = [
        "| condition | global F, dash/turn/kick (95% CI over runs) | global F, every action | runs | scored | answered as known | kicks answered (right / known) | paper (Table 1) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k in ordered_keys(scores):
        r = scores[k]
        kick = r["pooled_all"]["actions"].get("kick")
        answered = sum(row.get("kick", 0) for row in r["pooled_all"]["confusion"].values())
        kicks = (
            f"{answered} ({kick['correct']} / {kick['known']})" if kick else f"{answered} (0 / 0)"
        )
        lines.append(
            f"| {label(k)} | {_ci(r['paper_f'])} | {_ci(r['all_f'])} | {r['paper_f']['runs']} | {r['scored']} | "
            f"{_f(r.get('agreement'))} | {kicks} | {_f(r.get('paper'))} |"
        )
    return lines


def _agreement_lines(scores: dict) -> list[str]:
    """The same problem answered alike in original and in random order (sequences.experiments.agreement)."""
    a = (scores.get("ordering/random") or {}).get("order_agreement")
    if not a or not a["of"]:
        return []
    runs = ", ".join(f"{r['alike']} / {r['of']}" for r in a["runs"].values())
    lines = [
        f"The same problem answered alike in original and in random order: **{a['alike']} of "
        f"{a['of']} ({a['share']:.3f})**; per run {runs}."
    ]
    if a["differ"]:
        pairs = ", ".join(f"{d['original']} / {d['random']} {d['count']}" for d in a["differ"][:6])
        lines[0] += f" Answered otherwise (original / random): {pairs}."
    return [*lines, ""]


def _recovered_lines(scores: dict) -> list[str]:
    """How much of the gap between without and none removed connecting recovers."""
    rec = (scores.get("connecting/with") or {}).get("recovered")
    if not rec:
        return []
    parts = []
    for key, what in (("paper_f", "dash/turn/kick"), ("all_f", "every action")):
        r = rec.get(key)
        if not r or r["recovered"] is None:
            continue
        ci = f" [{r['low']:.2f}, {r['high']:.2f}]" if r["low"] is not None else ""
        parts.append(
            f"{r['recovered']:.2f}{ci} of a gap of {r['gap']:.3f} ({what}, {r['runs']} runs)"
        )
    if not parts:
        return []
    return [
        "Connecting recovered (with - without) / (none removed - without): "
        + "; ".join(parts)
        + " (95% interval: a bootstrap over runs).",
        "",
    ]


def _by_target_lines(scores: dict) -> list[str]:
    """Where the gap lies: each class of target's share answered as known per condition,
    its share of the gap (in answers) and what connecting recovers of it."""
    groups = (scores.get("connecting/with") or {}).get("by_target")
    if not groups:
        return []
    lines = [
        "Where the gap lies (answered as known, by target):",
        "",
        "| target | targets | none removed | without | with | of the gap | recovered |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for group, row in groups.items():
        if not {"with", "without", "whole"} <= set(row):
            continue
        share = row.get("gap_share")
        rec = row.get("recovered")
        lines.append(
            f"| {group} | {row['with']['targets']} | {row['whole']['agreement']:.3f} | "
            f"{row['without']['agreement']:.3f} | {row['with']['agreement']:.3f} | "
            f"{row['gap_answers']} answers" + (f" ({share:.0%})" if share is not None and row['gap_answers'] > 0 else "")
            + f" | {'-' if rec is None else f'{rec:.0%}'} |"
        )
    return [*lines, ""]


def _ablation_lines(scores: dict) -> list[str]:
    """What each component of the gap taken from the jump costs (sequences.experiments.ablation)."""
    ablation = (scores.get("connecting/whole") or {}).get("ablation") or {}
    rows, source = ablation.get("paper_f"), ablation.get("from", "the jump")
    if not rows:
        return []

    def iv(x, lo, hi, fmt):
        return "-" if x is None else fmt.format(x) + ("" if lo is None else f" [{fmt.format(lo)}, {fmt.format(hi)}]")

    lines = [
        f"## Ablation: the whole window with one component of the removed cases taken from {source}",
        "",
        f"Cost: none removed - ablated (global F, dash/turn/kick); share: of the gap between "
        f"none removed and without ({rows[0]['gap']:.3f}); 95% intervals, a bootstrap over runs.",
        "",
        f"| component from {source} | global F | cost | share of the gap | runs |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['component']} | {r['f']:.3f} | {iv(r['cost'], r['cost_low'], r['cost_high'], '{:+.3f}')} | "
            f"{iv(r['share'], r['share_low'], r['share_high'], '{:.2f}')} | {r['runs']} |"
        )
    return [*lines, ""]


def _per_action(r: dict) -> list[str]:
    out = [
        "| action | precision | recall | F | known | answered |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, s in r["pooled_all"]["actions"].items():
        out.append(
            f"| {name} | {s['precision']:.3f} | {s['recall']:.3f} | {s['f']:.3f} | {s['known']} | {s['answered']} |"
        )
    return out


def _confusion(r: dict) -> list[str]:
    conf = r["pooled_all"]["confusion"]
    cols = sorted({a for row in conf.values() for a in row} | set(conf))
    out = ["| known \\ answered | " + " | ".join(cols) + " |", "|" + " --- |" * (len(cols) + 1)]
    for k in sorted(conf):
        out.append(f"| {k} | " + " | ".join(str(conf[k].get(c, 0)) for c in cols) + " |")
    return out


def _plots(folder: Path, scores: dict) -> list[tuple[str, str]]:
    from .plots import conditions_plot, depth_plot, per_action_plot, rare_plot

    plots = folder / "plots"
    plots.mkdir(exist_ok=True)
    made = []
    keys = [k for k in ordered_keys(scores) if not k.startswith("depth/")]
    if keys:
        conditions_plot(
            plots / "f_conditions.png",
            [
                {"label": label(k), **scores[k]["paper_f"], "paper": scores[k].get("paper")}
                for k in keys
            ],
        )
        made.append(
            (
                "global F per condition, 95% intervals, the paper's figures as red diamonds",
                "plots/f_conditions.png",
            )
        )
    every = ordered_keys(scores)
    if every:
        per_action_plot(
            plots / "per_action.png",
            [
                (label(k), {a: s["f"] for a, s in scores[k]["pooled_all"]["actions"].items()})
                for k in every
            ],
        )
        made.append(("F per action and condition (pooled over runs)", "plots/per_action.png"))
    rare = [k for k in every if scores[k].get("rare", {}).get("interval")]
    if rare and all(k.startswith("mining/") for k in rare):
        rare_plot(
            plots / "rare.png",
            [{"label": label(k), **scores[k]["rare"]} for k in rare],
        )
        made.append(("the rare action's share answered, 95% intervals, the paper's as red diamonds", "plots/rare.png"))
    depth = [k for k in every if k.startswith("depth/")]
    if depth:
        pts = [
            (
                int(k.split("/d")[1]),
                scores[k]["paper_f"]["mean"],
                scores[k]["paper_f"]["low"],
                scores[k]["paper_f"]["high"],
            )
            for k in depth
        ]
        depth_plot(plots / "depth.png", [("this expert", pts)])
        made.append(("global F against the context before the target", "plots/depth.png"))
    return made


def write_report(
    folder: Path,
    scores: dict,
    meta: dict,
    presentation: dict | None = None,
    hidden: list | None = None,
    misses: list | None = None,
) -> Path:
    """``report.md``, ``report.json`` and ``plots/`` in ``folder``; the markdown's path."""
    folder = Path(folder)
    from .plots import NOT_DRAWN, available

    made = _plots(folder, scores) if scores and available() else []
    lines = [f"# Experiment: {meta.get('experiment')}", "", *_header_lines(meta)]
    if scores:
        lines += [
            "Global F is the mean of the per-action F (the paper's equations 1-4): first over the "
            "paper's actions (dash, turn and kick, those among the known answers), then over every "
            "action known (none and move included). Intervals: Student's t over runs.",
            "",
            *table1_lines(scores),
            "",
            *_agreement_lines(scores),
            *_recovered_lines(scores),
            *_by_target_lines(scores),
            *_ablation_lines(scores),
        ]
    lines += _rare_lines(scores) + _presentation_lines(presentation)
    for title, path in made:
        lines += [f"![{title}]({path})", ""]
    if scores and not available():
        lines += [NOT_DRAWN, ""]
    if misses:
        lines += ["## Answered otherwise than known: what the expert was shown", ""]
        lines += [
            f"- `{m['trial']}` step {m['step']}: known {m['known']}, answered {m['answered']}"
            + (f": [picture]({m['picture']})" if "picture" in m else "")
            for m in misses
        ]
        if not any("picture" in m for m in misses):
            lines += ["", "(pictures of what the expert was shown: `fakeserver experiment report FOLDER --miss-plots N`)"]
        lines.append("")
    for k in ordered_keys(scores):
        lines += [
            f"## {label(k)} (`{k}`)",
            "",
            *_per_action(scores[k]),
            "",
            "Confusion, pooled over runs:",
            "",
            *_confusion(scores[k]),
            "",
        ]
    lines += _hidden_lines(hidden) + _paper_lines()
    md = folder / "report.md"
    write_output(md, "\n".join(lines))
    data = {
        "meta": meta,
        "scores": scores,
        "presentation": presentation,
        "hidden_state": hidden,
        "plots": [p for _t, p in made],
        "misses": misses or [],
    }
    write_output((folder / "report.json"), json.dumps(data, indent=1) + "\n")
    return md


def _header_lines(meta: dict) -> list[str]:
    expert = meta.get("expert")
    if not expert:
        return []
    return [
        f"Expert `{expert}`, {meta.get('players', 1)} in one daemon, on the {meta.get('clock')} clock"
        + (f" (time scale {meta['time_scale']:g})" if meta.get("time_scale", 1.0) != 1.0 else "")
        + f"; case base `{meta.get('case_base')}`; seed {meta.get('seed')}"
        + (f"; shards {meta['shards']}" if meta.get("shards") else "")
        + ".",
        "",
    ]


def _rare_lines(scores: dict) -> list[str]:
    rare = [(k, scores[k]["rare"]) for k in ordered_keys(scores) if "rare" in scores[k]]
    if not rare:
        return []
    lines = [
        "## Rare action answered",
        "",
        "| condition | answered | of | share (95% Wilson interval) | paper |",
        "| --- | --- | --- | --- | --- |",
    ]
    for k, r in rare:
        p = PAPER_MINING.get(k.split("/", 1)[1])
        ci = r.get("interval")
        share = "-" if not r["of"] else f"{r['answered'] / r['of']:.3f}"
        if ci:
            share += f" [{ci[0]:.3f}, {ci[1]:.3f}]"
        paper = f"{p[0]} of {p[1]} ({p[0] / p[1]:.3f})" if p else "-"
        lines.append(f"| {label(k)} | {r['answered']} {r['action']} | {r['of']} | {share} | {paper} |")
    return [*lines, ""]


def _presentation_lines(presentation: dict | None) -> list[str]:
    if not presentation:
        return []
    return [
        "## Presentation",
        "",
        f"{presentation.get('problems', 0)} problems in {presentation.get('sequences', 0)} sequences, "
        f"{presentation.get('seconds', 0.0):.1f} s ({presentation.get('rate', 0.0):.0f} problems/s); "
        f"experts started again after exiting: {presentation.get('restarts', 0) - presentation.get('silenced', 0)}; "
        f"after falling silent while presenting: {presentation.get('silenced', 0)}; sequences presented "
        f"again after an incomplete (or a wedged expert's) presentation: {presentation.get('presented_again', presentation.get('represented', 0))}; never presented "
        f"whole: {len(presentation.get('unfinished', []))}.",
        "",
    ]


def _hidden_lines(hidden: list | None) -> list[str]:
    if not hidden:
        return []
    lines = ["## Hidden state: near-identical problems answered differently", ""]
    for n, h in enumerate(hidden, 1):
        lines += [
            f"### {n}. similarity {h['similarity']:.3f}: `{h['a']['key']}` {h['a']['action']} / `{h['b']['key']}` {h['b']['action']}",
            "",
            f"- `{h['a']['key']}` (time {h['a']['time']}) answered **{h['a']['action']}**, after {h['a']['before'] or 'nothing'}",
            f"  - sees: {h['a']['scene']}",
            f"- `{h['b']['key']}` (time {h['b']['time']}) answered **{h['b']['action']}**, after {h['b']['before'] or 'nothing'}",
            f"  - sees: {h['b']['scene']}",
            "",
        ]
    return lines


def _paper_lines() -> list[str]:
    return [
        "The paper's figures (Floyd & Esfandiari 2009, Table 1; CMUnited as the expert): "
        + ", ".join(f"{c} {v:.2f}" for (_e, c), v in PAPER_TABLE1.items())
        + f"; Section 6.3: {PAPER_MINING['mined'][0]} of {PAPER_MINING['mined'][1]} mined problems answered with a kick, "
        f"{PAPER_MINING['random'][0]} of {PAPER_MINING['random'][1]} drawn at random.",
        "",
    ]
