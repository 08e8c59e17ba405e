"""Connecting sequences: the paper's Algorithm 1 (Floyd & Esfandiari 2009, section 5).

``connectors(Ps, Pe, alpha)`` walks from a start problem Ps to an end problem Pe in small
steps, so that an expert with a world model meets the problem of interest coming from a
situation it knows:

1. every stimulus of Ps is matched with one of the same type in Pe (the same object where
   both are identified, such as the same flag; the rest by optimal assignment on their
   positions, :func:`sequences.similarity.pair_costs`' rules);
2. at each step every matched stimulus moves towards its match, each attribute by at most
   its bound (below);
3. a Ps stimulus without a match moves out across the nearest edge of the view cone (its
   direction only) and disappears once beyond it; a Pe stimulus without a match appears at
   the edge of the cone nearest to it, with its final values, and moves in;
4. this repeats until the problem equals Pe; ``connectors(P, P, alpha)`` is empty.

The matching is made once: every step moves each matched pair closer, so a recursion that
matched again would pair them the same way.

**What alpha bounds** (``mode="absolute"``, the default): between two consecutive problems
each attribute of each stimulus changes by at most ``alpha * RANGES[attr]``, rounded down to
a whole number of ``QUANTA[attr]``, the smallest change the wire shows (a direction is sent in
whole degrees, a distance in tenths), and at least one quantum (which binds only for tiny
alpha). Because the step is a whole number of quanta, what the codec writes changes by the
same steps (give or take one quantum of rounding at the last step). Ranges: distance 125.1 m (a player's maximum observation length), directions, body,
head and pointing angles 360 deg, distance change 10 m/cycle, direction change 360 deg/cycle;
body sense: stamina 8000 + extra (8050), effort 1, capacity 130600, speed 1.2 m/cycle, speed
direction 360 deg, head angle 180 deg. In ``mode="relative"`` each attribute moves by
at most ``alpha * |end - start|`` a step, so every matched stimulus arrives together.

Entering and leaving keep the count of each type between the start and end counts: an
entering stimulus appears only when a leaving one of its type disappears, except for those in
excess of the leavers, which appear at the first step. Close objects (seen within 3 m,
outside the cone) that have no match leave at the first step, and enter with their final
values (their turn comes as for the others).

The sequence's length is at most ``2 * ceil(1 / alpha) + 3`` steps in absolute mode (moving
in after the last leaver went out), and ``ceil(1 / alpha) + 1`` in relative mode when no
stimulus enters or leaves.

The result is arrays (:class:`Connection`): ``values[k, m, a]`` for step k, stimulus m,
attribute a, ``present[k, m]``, and the body sense per step; :meth:`Connection.problems`
turns them into :class:`Problem` values for sequence files.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from .field import LANDMARKS, visible_angle
from .problem import Problem
from .scene import BodySense, Scene, SeenObject, object_type
from .similarity import _identity, position

__all__ = [
    "ATTRS",
    "RANGES",
    "QUANTA",
    "BODY_ATTRS",
    "Connection",
    "connectors",
    "match_objects",
    "step_bounds",
]

ATTRS = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
RANGES = np.array([125.1, 360.0, 10.0, 360.0, 360.0, 360.0, 360.0])
QUANTA = np.array([0.1, 1.0, 0.01, 0.1, 1.0, 1.0, 1.0])
ANGULAR = np.array([False, True, False, False, True, True, True])
BODY_ATTRS = ("stamina", "effort", "capacity", "speed", "speed_dir", "head_angle")
BODY_RANGES = np.array([8050.0, 1.0, 130600.0, 1.2, 360.0, 180.0])
BODY_QUANTA = np.array([1.0, 0.001, 1.0, 0.01, 1.0, 1.0])
BODY_ANGULAR = np.array([False, False, False, False, True, True])


def step_bounds(
    alpha: float, ranges: np.ndarray = RANGES, quanta: np.ndarray = QUANTA
) -> np.ndarray:
    """The per-step bound of each attribute in absolute mode: ``alpha * range`` rounded down
    to a whole number of the wire's quanta, and at least one quantum."""
    return np.maximum(np.floor(alpha * ranges / quanta + 1e-9) * quanta, quanta)


def _angdiff(a, b):
    return (b - a + 180.0) % 360.0 - 180.0


def _values(o: SeenObject) -> list[float]:
    return [math.nan if getattr(o, k) is None else float(getattr(o, k)) for k in ATTRS]


def match_objects(a: tuple[SeenObject, ...], b: tuple[SeenObject, ...], team_a=None, team_b=None):
    """Pairs (i, j), unmatched start indices, unmatched end indices: by type, identity
    first, then optimal assignment (as the similarity measure matches)."""
    from scipy.optimize import linear_sum_assignment

    by_a: dict[str, list[int]] = {}
    by_b: dict[str, list[int]] = {}
    for i, o in enumerate(a):
        by_a.setdefault(object_type(o, team_a), []).append(i)
    for j, o in enumerate(b):
        by_b.setdefault(object_type(o, team_b), []).append(j)
    pairs, left, entering = [], [], []
    for t in sorted(set(by_a) | set(by_b)):
        ia, jb = by_a.get(t, []), by_b.get(t, [])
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
        if rest_a and rest_b:
            cost = np.full((len(rest_a), len(rest_b)), np.inf)
            for r, i in enumerate(rest_a):
                pa = position(a[i])
                for c, j in enumerate(rest_b):
                    if _identity(a[i]) is not None and _identity(b[j]) is not None:
                        continue
                    if a[i].close != b[j].close and a[i].kind != "player":
                        continue
                    pb = position(b[j])
                    cost[r, c] = math.hypot(pa[0] - pb[0], pa[1] - pb[1])
            finite = np.where(np.isfinite(cost), cost, 1e9)
            rows, cols = linear_sum_assignment(finite)
            taken_a, taken_b = set(), set()
            for r, c in zip(rows, cols, strict=True):
                if np.isfinite(cost[r, c]):
                    pairs.append((rest_a[r], rest_b[c]))
                    taken_a.add(r)
                    taken_b.add(c)
            left += [rest_a[r] for r in range(len(rest_a)) if r not in taken_a]
            entering += [rest_b[c] for c in range(len(rest_b)) if c not in taken_b]
        else:
            left += rest_a
            entering += rest_b
    return pairs, left, entering


def _walk(start, end, bound, angular, n):
    """Values at steps 1..n of attributes walking from ``start`` to ``end`` (arrays [m, A]),
    each moving at most ``bound`` (per attribute, or per element) a step. NaN stays NaN."""
    k = np.arange(1, n + 1, dtype=float)[:, None, None]
    diff = np.where(angular, _angdiff(start, end), end - start)
    moved = start + np.clip(diff, -k * bound, k * bound)
    moved = np.where(angular, (moved + 180.0) % 360.0 - 180.0, moved)
    # once within reach, exactly the end (no rounding residue, 180 stays 180)
    return np.where(np.abs(diff) <= k * bound + 1e-9, end, moved)


@attrs.frozen(eq=False)
class Connection:
    """A connecting sequence as arrays (steps 1..K; the last step equals Pe)."""

    objects: tuple[SeenObject, ...]  # identity of each stimulus m (values from its end or start)
    values: np.ndarray  # (K, M, A) float, NaN where an attribute is not given
    present: np.ndarray  # (K, M) bool
    body: np.ndarray  # (K, B) float
    start: Problem
    end: Problem

    def __len__(self) -> int:
        return self.values.shape[0]

    def problems(self, role: str = "connecting") -> list[Problem]:
        """The steps as problems, objects in the order rcssserver lists them; the last is Pe
        itself (its role kept)."""
        out = []
        n = len(self)
        order = sorted(range(len(self.objects)), key=lambda m: _see_order(self.objects[m]))
        for k in range(n - 1):
            objs = []
            for m in (m for m in order if self.present[k, m]):
                v = self.values[k, m]
                vals = {a: (None if math.isnan(v[i]) else float(v[i])) for i, a in enumerate(ATTRS)}
                vals["dir"] = vals["dir"] if vals["dir"] is not None else 0.0
                objs.append(attrs.evolve(self.objects[m], **vals))
            b = self.body[k]
            body_vals = {
                a: (None if math.isnan(b[i]) else float(b[i])) for i, a in enumerate(BODY_ATTRS)
            }
            for key in ("stamina", "effort", "speed"):
                if body_vals[key] is None:
                    body_vals[key] = getattr(self.start.scene.body, key)
            body = attrs.evolve(self.start.scene.body, **body_vals)
            scene = Scene(tuple(objs), body, ())
            out.append(Problem(scene, self.end.time, self.end.play_mode, role))
        if n:
            out.append(self.end)
        return out


_LANDMARK_RANK = {(lm.kind, lm.marker): i for i, lm in enumerate(LANDMARKS)}
_KIND_RANK = {"flag": 0, "goal": 0, "ball": 1, "player": 2, "line": 3}


def _see_order(o: SeenObject) -> tuple:
    """rcssserver's order in a see: landmarks (field order), the ball, players, lines."""
    return (
        _KIND_RANK[o.kind],
        _LANDMARK_RANK.get((o.kind, o.marker), 99),
        o.team or "",
        o.unum or 0,
    )


def _body_vec(b: BodySense) -> np.ndarray:
    return np.array(
        [math.nan if getattr(b, k) is None else float(getattr(b, k)) for k in BODY_ATTRS]
    )


def connectors(
    ps: Problem,
    pe: Problem,
    alpha: float = 0.05,
    *,
    mode: str = "absolute",
    team: str | None = None,
    half_angle: float | None = None,
    synch_see: bool = False,
) -> Connection:
    """The connecting problems from ``ps`` (excluded) to ``pe`` (included): empty when they
    are equal. ``half_angle`` is half the view cone in degrees (default: from Pe's view width,
    classic or synch-see)."""
    if not 0 < alpha <= 1:
        raise ValueError(f"alpha must be in (0, 1], not {alpha}")
    if mode not in ("absolute", "relative"):
        raise ValueError(f"mode must be 'absolute' or 'relative', not {mode!r}")
    a = ps.scene.objects or ()
    b = pe.scene.objects or ()
    if half_angle is None:
        half_angle = visible_angle(pe.scene.body.view_width, synch_see) / 2.0
    empty = np.zeros((0, 0, len(ATTRS)))
    if ps.scene == pe.scene:
        return Connection((), empty, np.zeros((0, 0), bool), np.zeros((0, len(BODY_ATTRS))), ps, pe)
    pairs, left, entering = match_objects(a, b, team, team)
    idents = [b[j] for _i, j in pairs] + [a[i] for i in left] + [b[j] for j in entering]
    M = len(idents)
    S = np.array(
        [_values(a[i]) for i, _j in pairs]
        + [_values(a[i]) for i in left]
        + [_values(b[j]) for j in entering]
    ).reshape(M, len(ATTRS))
    E = np.array(
        [_values(b[j]) for _i, j in pairs]
        + [_values(a[i]) for i in left]
        + [_values(b[j]) for j in entering]
    ).reshape(M, len(ATTRS))
    npair, nleft = len(pairs), len(left)
    # an attribute given on one side only takes the end's presence from the first step
    S = np.where(np.isnan(S) != np.isnan(E), E, S)
    dir_i = ATTRS.index("dir")
    bound = step_bounds(alpha)
    if mode == "relative":
        per = np.abs(np.where(ANGULAR, _angdiff(S, E), E - S)) * alpha
        per = np.where(np.isnan(per), 0.0, per)
        bound_m = np.maximum(per, 1e-12)
    else:
        bound_m = np.broadcast_to(bound, S.shape)
    # leavers: their direction goes to one quantum beyond the nearest edge
    Lsl = slice(npair, npair + nleft)
    # close ones, and ones already outside the cone (seen in a wider view), go at once
    close_left = np.array([a[i].close for i in left], dtype=bool) | (
        np.abs(S[Lsl, dir_i]) > half_angle
    )
    side = np.where(S[Lsl, dir_i] >= 0, 1.0, -1.0)
    E[Lsl, dir_i] = np.where(close_left, S[Lsl, dir_i], side * (half_angle + QUANTA[dir_i]))
    if mode == "relative" and nleft:
        bound_m = bound_m.copy()
        bound_m[Lsl, dir_i] = np.maximum(
            np.abs(E[Lsl, dir_i] - S[Lsl, dir_i]) * alpha, QUANTA[dir_i]
        )
    # entrants: from the nearest edge inwards
    Esl = slice(npair + nleft, M)
    close_in = np.array([b[j].close for j in entering], dtype=bool)
    edge = np.where(E[Esl, dir_i] >= 0, 1.0, -1.0) * half_angle
    S[Esl, dir_i] = np.where(close_in, E[Esl, dir_i], edge)
    if mode == "relative" and len(entering):
        bound_m = bound_m.copy()
        bound_m[Esl, dir_i] = np.maximum(
            np.abs(E[Esl, dir_i] - S[Esl, dir_i]) * alpha, QUANTA[dir_i]
        )

    # steps each stimulus needs
    signed = np.where(ANGULAR, _angdiff(S, E), E - S)  # (M, A), NaN where not given
    diff = np.abs(signed)
    need = np.ceil(np.nan_to_num(diff / bound_m) - 1e-9).max(axis=1) if M else np.zeros(0)
    need = need.astype(int)
    # leavers: gone at the step their direction passes the edge
    if nleft:
        # the first step at which the direction is beyond the edge
        b_dir = bound_m[Lsl, dir_i]
        cross = np.floor((half_angle - np.abs(S[Lsl, dir_i])) / b_dir + 1e-9).astype(int) + 1
        gone_at = np.where(close_left, 1, np.minimum(need[Lsl], np.maximum(cross, 1)))
    else:
        gone_at = np.zeros(0, int)
    # entrants appear as leavers of their type go (excess ones at step 1)
    types_left = [object_type(a[i], team) for i in left]
    appear = np.ones(len(entering), dtype=int)
    order_left = sorted(range(nleft), key=lambda r: (gone_at[r], r))
    for t in set(object_type(b[j], team) for j in entering):
        ent = [e for e, j in enumerate(entering) if object_type(b[j], team) == t]
        lv = [r for r in order_left if types_left[r] == t]
        # the last entrants swap with the leavers, the first ones (in excess) come at once
        for e, r in zip(ent[len(ent) - min(len(ent), len(lv)) :], lv, strict=False):
            appear[e] = gone_at[r]
    last_in = (appear + need[Esl]) if len(entering) else np.zeros(0, int)
    n_obj = max([0, *(need[:npair].tolist()), *(gone_at.tolist()), *(last_in.tolist())])
    B0, B1 = _body_vec(ps.scene.body), _body_vec(pe.scene.body)
    B0 = np.where(np.isnan(B0) != np.isnan(B1), B1, B0)
    bbound = step_bounds(alpha, BODY_RANGES, BODY_QUANTA)
    if mode == "relative":
        bbound = np.maximum(
            np.abs(np.where(BODY_ANGULAR, _angdiff(B0, B1), B1 - B0)) * alpha, 1e-12
        )
    bdiff = np.abs(np.where(BODY_ANGULAR, _angdiff(B0, B1), B1 - B0))
    n_body = int(np.ceil(np.nan_to_num(bdiff / bbound) - 1e-9).max()) if len(bdiff) else 0
    K = max(n_obj, n_body, 1)

    present = np.zeros((K, M), dtype=bool)
    if M:
        # one walk for all: a stimulus' own step count s is k for pairs and leavers, and
        # k - appear for entrants (0 when it appears, at the edge)
        ks = np.arange(1, K + 1, dtype=float)[:, None]
        offset = np.zeros(M)
        offset[Esl] = appear
        lim = np.maximum(ks - offset[None, :], 0.0)[:, :, None] * bound_m[None]  # (K, M, A)
        moved = S + np.clip(signed, -lim, lim)
        moved = np.where(ANGULAR, (moved + 180.0) % 360.0 - 180.0, moved)
        values = np.where(diff <= lim + 1e-9, E, moved)  # within reach: exactly the end
        present[:, :npair] = True
        present[:, Lsl] = ks < gone_at[None, :]
        present[:, Esl] = ks >= appear[None, :]
    else:
        values = np.empty((K, 0, len(ATTRS)))
    body = _walk(B0[None], B1[None], np.broadcast_to(bbound, B0[None].shape), BODY_ANGULAR, K)[:, 0]
    return Connection(tuple(idents), values, present, body, ps, pe)
