"""A campaign split into disjoint parts: ``--shard K/N`` (``fakeserver experiment``), whole
units of a run in each part, so that N parts together are exactly the whole design."""

from __future__ import annotations

__all__ = ["parse_shard", "shard"]


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` (1 <= K <= N) as (K, N)."""
    k, sep, n = text.partition("/")
    try:
        k_, n_ = int(k), int(n)
    except ValueError:
        raise ValueError(f"a shard is K/N, as 2/5, not {text!r}") from None
    if not sep or not 1 <= k_ <= n_:
        raise ValueError(f"a shard is K/N with 1 <= K <= N, not {text!r}")
    return k_, n_


def shard(trials: list, k: int, n: int) -> list:
    """The ``k``-th of ``n`` disjoint parts (1-based), whole units of a run: the trials
    sharing a ``tNNN`` (a connecting pick with and without, one depth target at every depth)
    stay together, so that each part is a fair sample of the conditions."""

    def unit(t) -> str:
        return t.id.rsplit("/", 1)[0]

    units = sorted({unit(t) for t in trials})
    mine = {u for j, u in enumerate(units) if j % n == k - 1}
    return [t for t in trials if unit(t) in mine]
