"""Plots for the reports (matplotlib, drawn to files with its Agg backend: no display)."""

from __future__ import annotations

__all__ = ["coverage_plot", "rounds_plot"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def coverage_plot(path, curves, threshold: float | None = None) -> None:
    """Coverage against the threshold T, one curve per (label, ((T, coverage), ...))."""
    plt = _pyplot()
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
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def rounds_plot(path, rounds: list[dict]) -> None:
    """Per acquisition round: coverage at T and offline global F of the test set, and the
    cases added."""
    plt = _pyplot()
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
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
