"""A plain, per-object reference implementation of the connectors, step by step as the
paper's Algorithm 1 reads (recursing one step at a time), to check the vectorised one against.

It matches plainly, object by object (``reference_match``: identity, then the assignment
rule ``sequences.connecting.stimuli.match_objects`` states), and then, one problem at a time, moves every
stimulus by at most its bound: matched ones toward their match, leavers
out across the nearest cone edge (gone once beyond it), entrants in from the edge once their
turn comes (when a leaver of their type goes, or at once when there are more entrants)."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from sequences.cases.field import visible_angle
from sequences.cases.scene import object_type
from sequences.store.similarity import position

# The tables of the reference, written here from what they stand for, not taken from the
# implementation (a wrong table there must show as a difference): the attributes of a seen
# object, each one's range over a game (a distance up to the field's diagonal and some,
# 125.1 m; a change of distance within 10 m a cycle; every angle over 360 degrees), the
# resolution the see message writes it in (``PROTOCOL_NOTES.md`` section 7: a distance in
# tenths of a metre, a direction in whole degrees; the changes in hundredths and tenths),
# and which are angles (they wrap at 180 degrees).
ATTRS = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
RANGES = (125.1, 360.0, 10.0, 360.0, 360.0, 360.0, 360.0)
QUANTA = np.array([0.1, 1.0, 0.01, 0.1, 1.0, 1.0, 1.0])
ANGULAR = np.array([False, True, False, False, True, True, True])


def step_bounds(alpha: float):
    """The most an attribute may move in one step: alpha of its range, in whole quanta of
    the wire (rounded down), at least one quantum (an array, for the tests' arithmetic)."""
    out = []
    for rng, q in zip(RANGES, QUANTA, strict=True):
        steps = math.floor(alpha * rng / q + 1e-9)
        out.append(max(steps, 1) * q)
    return np.array(out)


def _identity(o):
    """What names a seen object for certain: a player by its team and number (both seen),
    anything else by its marker; a close object (seen without a name) has none."""
    if o.close:
        return None
    if o.kind == "player":
        return (o.team, o.unum) if o.team is not None and o.unum is not None else None
    return o.marker or None


def reference_match(a, b, team=None):
    """Pairs (i, j), unmatched start indices, unmatched end indices, type by type: the k-th
    start object of an identity with the k-th end object of it; then, among the rest, a pair
    joins an unidentified object with another of its type (both close or neither, unless
    players); one candidate start (or end) object takes its nearest candidate, else the
    assignment with the most pairs and the least total distance."""
    types = sorted({object_type(o, team) for o in (*a, *b)})
    pairs, left, entering = [], [], []
    for t in types:
        ia = [i for i, o in enumerate(a) if object_type(o, team) == t]
        jb = [j for j, o in enumerate(b) if object_type(o, team) == t]
        names_b: dict = {}
        for j in jb:
            k = _identity(b[j])
            if k is not None:
                names_b.setdefault(k, []).append(j)
        rest_a, used = [], set()
        for i in ia:
            k = _identity(a[i])
            same = names_b.get(k) if k is not None else None
            if same:
                j = same.pop(0)
                pairs.append((i, j))
                used.add(j)
            else:
                rest_a.append(i)
        rest_b = [j for j in jb if j not in used]
        edges = {}
        for i in rest_a:
            for j in rest_b:
                if _identity(a[i]) is not None and _identity(b[j]) is not None:
                    continue
                if a[i].close != b[j].close and a[i].kind != "player":
                    continue
                pa, pb = position(a[i]), position(b[j])
                edges[i, j] = math.hypot(pa[0] - pb[0], pa[1] - pb[1])
        rows = sorted({i for i, _ in edges})
        cols = sorted({j for _, j in edges})
        chosen = []
        if len(rows) == 1 or len(cols) == 1:
            chosen = [min(edges, key=lambda e: (edges[e], e[0], e[1]))]
        elif edges:
            m = [[edges.get((i, j), 1e9) for j in cols] for i in rows]
            for r, c in zip(*linear_sum_assignment(m), strict=True):
                if (rows[r], cols[c]) in edges:
                    chosen.append((rows[r], cols[c]))
        pairs += chosen
        left += [i for i in rest_a if i not in {i for i, _ in chosen}]
        entering += [j for j in rest_b if j not in {j for _, j in chosen}]
    return pairs, left, entering


def _val(o, a):
    v = getattr(o, a)
    return math.nan if v is None else float(v)


def _toward(x, target, bound, angular):
    if math.isnan(x) or math.isnan(target):
        return target
    d = ((target - x + 180.0) % 360.0 - 180.0) if angular else target - x
    if abs(d) <= bound + 1e-9:  # within reach: arrive exactly (no rounding residue)
        return target
    d = max(-bound, min(bound, d))
    y = x + d
    return ((y + 180.0) % 360.0 - 180.0) if angular else y


def reference_connectors(ps, pe, alpha, team=None, synch_see=False):
    a = ps.scene.objects or ()
    b = pe.scene.objects or ()
    if ps.scene == pe.scene:
        return []
    half = visible_angle(pe.scene.body.view_width, synch_see) / 2.0
    bounds = step_bounds(alpha)
    pairs, left, entering = reference_match(a, b, team)
    di = ATTRS.index("dir")
    # each stimulus: [current values, target values, state]
    stim = []
    for i, j in pairs:
        cur = [_val(a[i], k) for k in ATTRS]
        tgt = [_val(b[j], k) for k in ATTRS]
        cur = [t if math.isnan(c) != math.isnan(t) else c for c, t in zip(cur, tgt, strict=True)]
        stim.append({"cur": cur, "tgt": tgt, "on": True, "kind": "pair", "obj": b[j]})
    for i in left:
        cur = [_val(a[i], k) for k in ATTRS]
        tgt = list(cur)
        side = 1.0 if cur[di] >= 0 else -1.0
        if not a[i].close and abs(cur[di]) <= half:
            tgt[di] = side * (half + QUANTA[di])
        stim.append(
            {
                "cur": cur,
                "tgt": tgt,
                "on": True,
                "kind": "leave",
                "obj": a[i],
                "type": object_type(a[i], team),
                "close": a[i].close,
            }
        )
    for j in entering:
        tgt = [_val(b[j], k) for k in ATTRS]
        cur = list(tgt)
        if not b[j].close:
            cur[di] = (1.0 if tgt[di] >= 0 else -1.0) * half
        stim.append(
            {
                "cur": cur,
                "tgt": tgt,
                "on": False,
                "kind": "enter",
                "obj": b[j],
                "type": object_type(b[j], team),
                "close": b[j].close,
                "waiting": True,
            }
        )
    # entrants beyond the number of leavers of their type (or close ones) come in at once
    for s in stim:
        if s["kind"] == "enter":
            t = s["type"]
            leavers = sum(1 for x in stim if x["kind"] == "leave" and x["type"] == t)
            entrants = sum(1 for x in stim if x["kind"] == "enter" and x["type"] == t)
            rank = sum(
                1
                for x in stim
                if x["kind"] == "enter" and x["type"] == t and stim.index(x) < stim.index(s)
            )
            s["at_once"] = rank < entrants - leavers  # the first ones, in excess, come at once
    steps = []
    for _k in range(1000):
        gone_now = []
        for s in stim:
            if s["kind"] == "enter" and s["on"]:
                s["cur"] = [
                    _toward(c, t, bd, ang)
                    for c, t, bd, ang in zip(s["cur"], s["tgt"], bounds, ANGULAR, strict=True)
                ]
            elif s["kind"] != "enter" and s["on"]:
                s["cur"] = [
                    _toward(c, t, bd, ang)
                    for c, t, bd, ang in zip(s["cur"], s["tgt"], bounds, ANGULAR, strict=True)
                ]
                if s["kind"] == "leave" and (
                    s["close"] or abs(s["cur"][di]) > half or s["tgt"] == s["cur"]
                ):
                    s["on"] = False
                    gone_now.append(s["type"])
        # entrants appear: at once (first step), or as leavers of their type go, in order
        for s in stim:
            if s["kind"] == "enter" and s["waiting"]:
                if s["at_once"]:
                    s["on"], s["waiting"] = True, False
                elif s["type"] in gone_now:
                    gone_now.remove(s["type"])
                    s["on"], s["waiting"] = True, False
        steps.append([(s["obj"], list(s["cur"])) for s in stim if s["on"]])
        done = all(
            (not s["on"] and s["kind"] == "leave")
            or (
                s["on"]
                and all(
                    (math.isnan(c) and math.isnan(t)) or c == t
                    for c, t in zip(s["cur"], s["tgt"], strict=True)
                )
            )
            for s in stim
        )
        if done:
            break
    return steps
