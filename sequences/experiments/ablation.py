"""What the last cycles give the expert, one component at a time (issue 27, part 2).

A connecting pick has a window of real cases ending at its target, and a gap: the ``k``
cases just before the target that ``without`` removes (the jump). The ablation shows the
target after its **whole window** with one component of the gap's cycles taken from the
jump instead, everything else as it was recorded:

=============  ==============================================================================
``hears``      nothing heard in the gap (the jump hears nothing between)
``body``       the gap's sense_body is the one before it (the jump's last body sense: the
               counters, stamina, speed and head angle stand still, then jump at the target)
``ball``       the ball in the gap's sees as in the last see before the gap
``players``    the players in the gap's sees as in the last see before the gap
``landmarks``  the flags, goals and lines of the gap's sees as in the last see before it:
               the observer sees itself not move (its own pose)
``unseen``     what the target does not see (what only memory carries to it) as in the last
               see before the gap; what the target sees runs as recorded
``changes``    the ball's and players' ``dist_chg``/``dir_chg`` in the gap's sees are the ones
               the last see before it gave the same object (0 for one it did not show)
``clock``      the wire time stands still through the gap, so that the target comes one cycle
               after the case before the gap, as after the jump
``all``        every one of them at once: what the jump takes, with the gap's cycles (and the
               expert's commands in them) still there
=============  ==============================================================================

The cost of a component is what the whole window loses with it taken from the jump
(``whole - ablated``), and its share of the gap (``(whole - ablated) / (whole - without)``);
:func:`ablation_rows` gives both with a bootstrap interval over runs (a run's conditions are
the same picks, so a run is resampled whole).
"""

from __future__ import annotations

import attrs
import numpy as np

from ..cases.problem import Problem
from ..cases.scene import Scene, SeenObject
from ..connecting.build import case_problem, case_problems
from .recovery import recovered

__all__ = ["COMPONENTS", "CONDITIONS", "check_components", "ablated_problems", "ablation_rows"]

COMPONENTS = ("hears", "body", "ball", "players", "landmarks", "unseen", "changes", "clock")
#: the ablation's conditions of a connecting campaign, one per component and ``all``
CONDITIONS = tuple(f"ablate-{c}" for c in (*COMPONENTS, "all"))
_RANK = {"flag": 0, "goal": 0, "ball": 1, "player": 2, "line": 3}  # rcssserver's order in a see
_LANDMARKS = {"flag", "goal", "line"}


def check_components(components) -> None:
    """ValueError naming what of ``components`` is neither a component nor ``all``."""
    unknown = sorted(set(components) - {*COMPONENTS, "all"})
    if unknown:
        raise ValueError(f"unknown component(s) {', '.join(unknown)}; known: {', '.join(COMPONENTS)}, all")


def _held(objects, reference, which) -> tuple[SeenObject, ...]:
    """``objects`` with those ``which`` selects replaced by ``reference``'s that it selects."""
    kept = [o for o in objects if not which(o)]
    kept += [o for o in (reference or ()) if which(o)]
    return tuple(sorted(kept, key=lambda o: _RANK.get(o.kind, 4)))


def _changes_held(objects, reference) -> tuple[SeenObject, ...]:
    """The movers' changes as ``reference`` gave them (the objects taken from it as they are)."""
    last = {o.identity: o for o in (reference or ()) if o.dist_chg is not None}
    theirs = {id(o) for o in reference or ()}
    out = []
    for o in objects:
        if o.kind in ("ball", "player") and o.dist_chg is not None and id(o) not in theirs:
            r = last.get(o.identity)
            o = attrs.evolve(
                o,
                dist_chg=r.dist_chg if r is not None else 0.0,
                dir_chg=r.dir_chg if r is not None else 0.0,
            )
        out.append(o)
    return tuple(out)


def _see(objects, reference, target_ids, parts) -> tuple[SeenObject, ...]:
    """A gap see with the see components ``parts`` taken from ``reference``."""
    if {"ball", "players", "landmarks"} <= parts:  # all of it: the see before the gap
        return objects if reference is None else reference
    selectors = {
        "ball": lambda o: o.kind == "ball",
        "players": lambda o: o.kind == "player",
        "landmarks": lambda o: o.kind in _LANDMARKS,
        "unseen": lambda o: o.identity not in target_ids,
    }
    for part in ("ball", "players", "landmarks", "unseen"):
        if part in parts:
            objects = _held(objects, reference, selectors[part])
    if "changes" in parts:
        objects = _changes_held(objects, reference)
    return objects


def ablated_problems(
    whole, removed: int, components, role: str = "context", donor=None
) -> list[Problem]:
    """The problems of a connecting pick's ``whole`` window (its cases, the target last) with
    ``components`` of the ``removed`` cases before the target taken from the jump (module
    docstring), or, given ``donor`` (the connector's steps, the last of them just before the
    target, one a cycle), from the connector: the gap's ``i``-th cycle from the step as far
    from the target (the case before the gap's where the connector took fewer steps). A
    connector has no hears and a running clock: ``hears`` and ``clock`` are the jump's
    either way. The cases before the gap keep ``role``; the target is ``target``."""
    check_components(components)
    parts = set(COMPONENTS if "all" in components else components)
    if not 1 <= removed <= len(whole) - 2:
        raise ValueError(f"removed must be within 1..{len(whole) - 2}, not {removed}")
    before, gap, target = whole[: -1 - removed], whole[-1 - removed : -1], whole[-1]
    last = before[-1]
    seen = next((c.scene.objects for c in reversed(before) if c.scene.objects is not None), None)
    target_ids = {o.identity for o in target.scene.objects or ()}
    donors = [None] * removed
    if donor is not None:
        donors = [None] * max(0, removed - len(donor)) + [q.scene for q in list(donor)[-removed:]]
    out = case_problems(before, role)
    previous = last
    for c, given in zip(gap, donors, strict=True):
        p = case_problem(c, role, after=previous)
        previous = c
        scene = c.scene
        objects = scene.objects
        ref, body = (seen, last.scene.body) if given is None else (given.objects, given.body)
        if objects is not None and parts & {"ball", "players", "landmarks", "unseen", "changes"}:
            objects = _see(objects, ref, target_ids, parts)
        scene = Scene(
            objects,
            body if "body" in parts else scene.body,
            () if "hears" in parts else scene.heard,
        )
        out.append(attrs.evolve(p, scene=scene, clock_stopped=p.clock_stopped or "clock" in parts))
    out.append(case_problem(target, "target", after=whole[-2]))
    return out


def _diff_interval(a: np.ndarray, b: np.ndarray, level: float, resamples: int, seed: int):
    """The mean of ``a - b`` over runs and its percentile bootstrap interval."""
    d = a - b
    if len(d) < 2:
        return float(d.mean()), None, None
    idx = np.random.default_rng(seed).integers(0, len(d), size=(resamples, len(d)))
    tail = (1.0 - level) / 2.0 * 100.0
    lo, hi = np.percentile(d[idx].mean(axis=1), [tail, 100.0 - tail])
    return float(d.mean()), float(lo), float(hi)


def ablation_rows(per_run: dict, level: float = 0.95, resamples: int = 4000, seed: int = 0) -> list[dict]:
    """For each ablated condition of ``per_run`` (condition -> {run: global F}, with
    ``whole`` and ``without``): its F, its cost (``whole - ablated``, with an interval) and
    the share of the gap it costs (``1 - recovered(ablated, without, whole)``, with one);
    in :data:`CONDITIONS` order, over the runs all three have."""
    rows = []
    whole, without = per_run.get("whole"), per_run.get("without")
    if not whole or not without:
        return rows
    for cond in CONDITIONS:
        ab = per_run.get(cond)
        runs = sorted(set(ab or ()) & set(whole) & set(without))
        if not runs:
            continue
        a, w = (np.array([d[r] for r in runs], dtype=float) for d in (ab, whole))
        cost, lo, hi = _diff_interval(w, a, level, resamples, seed)
        kept = recovered({r: ab[r] for r in runs}, without, whole, level, resamples, seed)
        share = None if kept["recovered"] is None else 1.0 - kept["recovered"]
        rows.append(
            {
                "condition": cond,
                "component": cond.removeprefix("ablate-"),
                "f": float(a.mean()),
                "cost": cost,
                "cost_low": lo,
                "cost_high": hi,
                "share": share,
                "share_low": None if kept["high"] is None else 1.0 - kept["high"],
                "share_high": None if kept["low"] is None else 1.0 - kept["low"],
                "gap": kept["gap"],
                "runs": len(runs),
            }
        )
    return rows
