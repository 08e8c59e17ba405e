"""Plots for the reports (matplotlib, drawn to files with its Agg backend: no display).

matplotlib is the optional extra ``plot`` (``pip install 'rcss-fakeserver[plot]'``): without
it the reports are written without their pictures and say so (:data:`NOT_DRAWN`), and a
command asked for a picture fails with :data:`MISSING`."""

from __future__ import annotations

__all__ = [
    "MISSING",
    "NOT_DRAWN",
    "PlotsUnavailable",
    "available",
    "refused",
    "where",
    "save",
    "coverage_plot",
    "rounds_plot",
    "learning_plot",
    "conditions_plot",
    "per_action_plot",
    "depth_plot",
]

MISSING = "pictures need matplotlib: pip install 'rcss-fakeserver[plot]'"
NOT_DRAWN = "Plots not drawn: matplotlib is not installed (`pip install 'rcss-fakeserver[plot]'`)."


class PlotsUnavailable(RuntimeError):
    """A picture was asked for and matplotlib is not installed."""


def available() -> bool:
    """matplotlib can be imported (the ``plot`` extra is installed)."""
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def where(folder) -> str:
    """Where a report's pictures are, for the line that names the report."""
    from pathlib import Path

    return f"plots in {Path(folder) / 'plots'}" if available() else f"no plots: {MISSING}"


def refused(command: str) -> bool:
    """Before any work: a command asked for a picture without matplotlib says so on stderr
    (its exit code is then 2)."""
    if available():
        return False
    import sys

    print(f"fakeserver {command}: {MISSING}", file=sys.stderr)
    return True


def pyplot():
    if not available():
        raise PlotsUnavailable(MISSING)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(plt, fig, path) -> None:
    """Lay the figure out, write it (PNG or SVG by the file's name) and let it go."""
    from pathlib import Path

    from sequences.cases.storage import atomic_output

    fig.tight_layout()
    try:
        with atomic_output(path, "wb") as fh:  # a failure leaves the old picture or none
            fig.savefig(fh, format=Path(path).suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)


def coverage_plot(path, curves, threshold: float | None = None) -> None:
    """Coverage against the threshold T, one curve per (label, ((T, coverage), ...))."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for label, sweep in curves:
        ax.plot([t for t, _c in sweep], [c for _t, c in sweep], marker="o", label=label)
    if threshold is not None:
        ax.axvline(threshold, color="grey", linestyle=":", label=f"T = {threshold:g}")
    ax.set_xlabel("threshold T (similarity)")
    ax.set_ylabel("coverage: share of test stimuli >= T")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    save(plt, fig, path)


def rounds_plot(path, rounds: list[dict]) -> None:
    """Per acquisition round: coverage at T and offline global F of the test set, and the
    cases added."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    xs = [r["round"] for r in rounds]
    ax.plot(xs, [r["coverage"] for r in rounds], marker="o", label="coverage at T")
    ax.plot(xs, [r["global_f"] for r in rounds], marker="s", label="offline global F")
    ax.set_xlabel("round (0: the first case base)")
    ax.set_ylim(0, 1.02)
    ax.set_xticks(xs)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.bar(xs, [r.get("added", 0) for r in rounds], alpha=0.2, color="grey", label="cases added")
    ax2.set_ylabel("cases added")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower right")
    save(plt, fig, path)


def learning_plot(path, curve: dict, title: str, action: str | None = None, key: str = "global_f") -> None:
    """The learner's curve, one line an arm: global F (``key`` ``paper_f``: over the paper's
    actions; or ``action``'s F) on the test set against the cases the first case base was
    grown by (their mean over seeds), with the 95% interval over seeds as a band."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=100)
    for arm, points in curve.items():
        xs = [p["added"]["mean"] for p in points]
        vals = [p.get(key, {}) if action is None else p["f"].get(action, {}) for p in points]
        ys = [v.get("mean") or 0.0 for v in vals]
        ax.plot(xs, ys, marker="o", label=arm)
        lo = [v["low"] if v.get("low") is not None else y for v, y in zip(vals, ys, strict=True)]
        hi = [v["high"] if v.get("high") is not None else y for v, y in zip(vals, ys, strict=True)]
        ax.fill_between(xs, lo, hi, alpha=0.2)
    ax.set_xlabel("cases added to the first case base")
    what = "global F (dash, turn, kick)" if key == "paper_f" else "global F"
    ax.set_ylabel(f"{what} on the test set" if action is None else f"F of {action} on the test set")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    save(plt, fig, path)


def conditions_plot(path, rows: list[dict], paper: dict | None = None) -> None:
    """Global F per condition (mean over runs, 95% interval as error bars), the paper's
    figure beside each where it has one. ``rows``: label, mean, low, high."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(4, 1.3 * len(rows) + 2), 4), dpi=100)
    xs = range(len(rows))
    means = [r["mean"] or 0.0 for r in rows]
    err = [
        [max(0.0, m - (r["low"] if r["low"] is not None else m)) for m, r in zip(means, rows, strict=True)],
        [max(0.0, (r["high"] if r["high"] is not None else m) - m) for m, r in zip(means, rows, strict=True)],
    ]
    ax.bar(xs, means, yerr=err, capsize=4, color="tab:blue", alpha=0.8, label="this expert")
    marks = [(x, r["paper"]) for x, r in zip(xs, rows, strict=True) if r.get("paper") is not None]
    if marks:
        ax.scatter([x for x, _p in marks], [p for _x, p in marks], color="tab:red", marker="D", zorder=3, label="paper (CMUnited)")
    ax.set_xticks(list(xs))
    ax.set_xticklabels([r["label"] for r in rows], rotation=15)
    ax.set_ylabel("global F (dash, turn, kick)")
    ax.set_ylim(0, 1.05)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="lower left")
    save(plt, fig, path)


def rare_plot(path, rows: list[dict]) -> None:
    """The share of problems answered with the rare action per condition (mining), with
    its 95% interval and the paper's share where it has one. ``rows``: label, action,
    answered, of, interval, paper ([k, n] or absent)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(4, 1.3 * len(rows) + 2), 4), dpi=100)
    xs = range(len(rows))
    shares = [r["answered"] / r["of"] if r["of"] else 0.0 for r in rows]
    err = [
        [s - r["interval"][0] for s, r in zip(shares, rows, strict=True)],
        [r["interval"][1] - s for s, r in zip(shares, rows, strict=True)],
    ]
    ax.bar(xs, shares, yerr=err, capsize=4, color="tab:blue", alpha=0.8, label="this expert")
    for x, s, r in zip(xs, shares, rows, strict=True):
        ax.annotate(f"{r['answered']} of {r['of']}", (x, s), textcoords="offset points", xytext=(0, 4), ha="center", fontsize="small")
    marks = [(x, r["paper"][0] / r["paper"][1]) for x, r in zip(xs, rows, strict=True) if r.get("paper")]
    if marks:
        ax.scatter([x for x, _p in marks], [p for _x, p in marks], color="tab:red", marker="D", zorder=3, label="paper (CMUnited)")
    ax.set_xticks(list(xs))
    ax.set_xticklabels([r["label"] for r in rows], rotation=15)
    ax.set_ylabel(f"share answered with {rows[0]['action']}" if rows else "share")
    ax.set_ylim(0, 1.05)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper right")
    save(plt, fig, path)


def per_action_plot(path, conditions: list[tuple[str, dict]]) -> None:
    """F per action, grouped by action, one bar per condition (``{action: F}``)."""
    plt = pyplot()
    actions = sorted({a for _c, fs in conditions for a in fs})
    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(actions) + 2), 4), dpi=100)
    width = 0.8 / max(1, len(conditions))
    for k, (label, fs) in enumerate(conditions):
        ax.bar([i + k * width for i in range(len(actions))], [fs.get(a, 0.0) for a in actions], width, label=label)
    ax.set_xticks([i + 0.4 - width / 2 for i in range(len(actions))])
    ax.set_xticklabels(actions)
    ax.set_ylabel("F (pooled over runs)")
    ax.set_ylim(0, 1.05)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize="small")
    save(plt, fig, path)


def depth_plot(path, curves: list[tuple[str, list[tuple[int, float, float | None, float | None]]]]) -> None:
    """Global F against the context length, one curve per expert: (depth, mean, low, high)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for label, pts in curves:
        xs = [p[0] for p in pts]
        ax.plot(xs, [p[1] for p in pts], marker="o", label=label)
        if all(p[2] is not None for p in pts):
            ax.fill_between(xs, [p[2] for p in pts], [p[3] for p in pts], alpha=0.2)
    ax.set_xscale("symlog", linthresh=1)
    ax.set_xlabel("real cycles of context before the target")
    ax.set_ylabel("global F (dash, turn, kick)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend()
    save(plt, fig, path)
