"""Scene similarity after Floyd, Esfandiari and Lam (FLAIRS 2008), as the ICCBR 2009 paper
uses it.

Objects are compared only within their type (ball, goal, flag, line, teammate, opponent,
unknown player), positions in the agent's own frame: an object at distance d and direction
a (degrees, relative to the head) is at ``(d cos a, d sin a)``.

Within a type:

1. objects identified on both sides (the same flag ``f r t``, goal, line, or player
   TEAM UNUM) are paired by identity;
2. the rest are paired by optimal assignment (``scipy.optimize.linear_sum_assignment``) on
   their distances, never pairing two objects that are both identified but differently
   (another flag is not this flag); an object seen only because it is close (identity
   unknown) pairs with close objects of its kind;
3. a pair costs ``min(|p - q|, CAP) / CAP``; an object left without a partner costs 1.

The type's dissimilarity is the sum of its costs over the number of units (pairs, and
objects left alone), in [0, 1]. The scene
similarity is ``1 - sum_t w_t d_t / sum_t w_t`` over the types present in either scene, in
[0, 1], 1 for identical scenes, and symmetric (assignment and identity pairing are). Two
scenes without any object (or without a see) are identical (1); a scene with a see and one
without have similarity 0.

Constants (documented in ``docs/similarity.md``): ``CAP`` = 20 m (a matched pair farther
apart than that is as bad as no match); an object without a distance (low quality) is placed
at ``CAP`` along its direction; ``TYPE_WEIGHTS`` below (the ball matters most for the agents
studied; flags mostly tell where the agent is, lines little).
"""

from __future__ import annotations

import math

import numpy as np

from ..cases.scene import Scene, SeenObject, object_type

__all__ = ["CAP", "TYPE_WEIGHTS", "similarity", "type_of", "position", "pair_costs"]

CAP = 20.0
TYPE_WEIGHTS = {
    "ball": 1.0,
    "goal": 0.6,
    "flag": 0.3,
    "line": 0.1,
    "teammate": 0.5,
    "opponent": 0.5,
    "unknown player": 0.3,
}


def position(o: SeenObject) -> tuple[float, float]:
    d = CAP if o.dist is None else o.dist
    a = math.radians(o.dir)
    return d * math.cos(a), d * math.sin(a)


def type_of(o: SeenObject, own_team: str | None) -> str:
    return object_type(o, own_team)


def identity(o: SeenObject):
    """A key that names the object, or None when its identity is not fully seen."""
    if o.close:
        return None
    if o.kind == "player":
        return None if o.team is None or o.unum is None else (o.team, o.unum)
    return o.marker or None


_NO_PAIR = 2.0  # what a forbidden pair costs: the same as leaving both objects alone


def pair_costs(a: list[SeenObject], b: list[SeenObject]) -> tuple[float, int]:
    """(total cost, units) for two lists of objects of one type: a unit is a pair or an
    object left alone; each costs at most 1, so ``total / units`` is in [0, 1]."""
    if not a and not b:
        return 0.0, 0
    ids_b: dict = {}
    for j, o in enumerate(b):
        k = identity(o)
        if k is not None:
            ids_b.setdefault(k, []).append(j)
    total = 0.0
    pairs = 0
    used_b = set()
    rest_a = []
    for i, o in enumerate(a):
        k = identity(o)
        same = ids_b.get(k) if k is not None else None
        j = same.pop(0) if same else None  # the same name twice pairs in order
        if j is not None:
            pa, pb = position(o), position(b[j])
            total += min(math.hypot(pa[0] - pb[0], pa[1] - pb[1]), CAP) / CAP
            used_b.add(j)
            pairs += 1
        else:
            rest_a.append(i)
    rest_b = [j for j in range(len(b)) if j not in used_b]
    alone = len(rest_a) + len(rest_b)
    if rest_a and rest_b:
        cost = np.full((len(rest_a), len(rest_b)), _NO_PAIR)
        for r, i in enumerate(rest_a):
            oa = a[i]
            ka = identity(oa)
            pa = position(oa)
            for c, j in enumerate(rest_b):
                ob = b[j]
                if ka is not None and identity(ob) is not None:
                    continue  # both named, and not the same: never a pair
                if oa.close != ob.close and oa.kind != "player":
                    continue  # a close landmark pairs only with close landmarks
                pb = position(ob)
                cost[r, c] = min(math.hypot(pa[0] - pb[0], pa[1] - pb[1]), CAP) / CAP
        # Among the cheapest matchings prefer the one with the most pairs (a pair may cost as
        # much as two objects alone): the result then depends on the costs only, not on the
        # order of the objects, which keeps the measure symmetric.
        from scipy.optimize import linear_sum_assignment  # imported when first needed (30 MB)

        rows, cols = linear_sum_assignment(np.where(cost < _NO_PAIR, cost - 1e-9, cost))
        chosen = cost[rows, cols]
        real = chosen < _NO_PAIR
        total += float(chosen[real].sum())
        pairs += int(real.sum())
        alone -= 2 * int(real.sum())
    total += alone
    return total, pairs + alone


def similarity(
    s1: Scene,
    s2: Scene,
    team1: str | None = None,
    team2: str | None = None,
    weights: dict[str, float] | None = None,
) -> float:
    """The similarity of two scenes in [0, 1]. ``team1`` and ``team2`` are the observers'
    teams (they tell teammates from opponents)."""
    weights = TYPE_WEIGHTS if weights is None else weights
    o1, o2 = s1.objects, s2.objects
    if o1 is None or o2 is None:
        return 1.0 if o1 is None and o2 is None else 0.0
    by1: dict[str, list] = {}
    by2: dict[str, list] = {}
    for o in o1:
        by1.setdefault(type_of(o, team1), []).append(o)
    for o in o2:
        by2.setdefault(type_of(o, team2), []).append(o)
    num = den = 0.0
    for t in set(by1) | set(by2):
        w = weights.get(t, 0.0)
        if w <= 0:
            continue
        cost, units = pair_costs(by1.get(t, []), by2.get(t, []))
        num += w * cost / units
        den += w
    if den == 0:
        return 1.0
    return min(1.0, max(0.0, 1.0 - num / den))  # in [0, 1] despite rounding
