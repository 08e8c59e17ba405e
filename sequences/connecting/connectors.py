"""Connecting sequences: the paper's Algorithm 1 (Floyd & Esfandiari 2009, section 5).

``connectors(Ps, Pe, alpha)`` walks from a start problem Ps to an end problem Pe in small
steps, so that an expert with a world model meets the problem of interest coming from a
situation it knows:

1. every stimulus of Ps is matched with one of the same type in Pe (the same object where
   both are identified, such as the same flag; the rest by assignment on their positions,
   :func:`match_objects` states the rule);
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

:func:`connect_many` computes many pairs of a :class:`SceneTable` (problems as columns) in
one pass of array operations; :func:`connectors` is one pair of it.
"""

from __future__ import annotations

import attrs
import numpy as np

from ..cases.field import visible_angle
from ..cases.problem import Problem
from .connection import Connection
from .stimuli import ATTRS, BODY_ATTRS, N_TYPES, NO_TEAM, WIDTHS, SceneTable, Side, match_objects

__all__ = [
    "ATTRS",
    "RANGES",
    "QUANTA",
    "BODY_ATTRS",
    "Connection",
    "SceneTable",
    "connect_many",
    "connectors",
    "step_bounds",
]

RANGES = np.array([125.1, 360.0, 10.0, 360.0, 360.0, 360.0, 360.0])
QUANTA = np.array([0.1, 1.0, 0.01, 0.1, 1.0, 1.0, 1.0])
ANGULAR = np.array([False, True, False, False, True, True, True])
BODY_RANGES = np.array([8050.0, 1.0, 130600.0, 1.2, 360.0, 180.0])
BODY_QUANTA = np.array([1.0, 0.001, 1.0, 0.01, 1.0, 1.0])
BODY_ANGULAR = np.array([False, False, False, False, True, True])


def step_bounds(
    alpha: float, ranges: np.ndarray = RANGES, quanta: np.ndarray = QUANTA
) -> np.ndarray:
    """The per-step bound of each attribute in absolute mode: ``alpha * range`` rounded down
    to a whole number of the wire's quanta, and at least one quantum."""
    return np.maximum(np.floor(alpha * ranges / quanta + 1e-9) * quanta, quanta)


_ANG = np.flatnonzero(ANGULAR).tolist()
_BODY_ANG = np.flatnonzero(BODY_ANGULAR).tolist()
_DIR = ATTRS.index("dir")
_EXTRA_ANG = [a - 2 for a in _ANG if a >= 2]  # the angles among the attributes after dir


def _wrap_rows(x: np.ndarray, rows) -> np.ndarray:
    """``x`` with the angles in rows ``rows`` (attributes first) brought into [-180, 180),
    in place. Only the values outside are touched: a float remainder over every element,
    NaN included, costs more than the rest of a connection."""
    for r in rows:
        v = x[r]
        with np.errstate(invalid="ignore"):
            out = (v >= 180.0) | (v < -180.0)
        if out.any():
            v[out] = (v[out] + 180.0) % 360.0 - 180.0
    return x


def _steps_to(diff: np.ndarray, bound, axis: int) -> np.ndarray:
    """Steps of ``bound`` each to cover ``diff`` in every attribute along ``axis`` (NaN:
    not given, no steps)."""
    with np.errstate(invalid="ignore"):
        steps = np.fmax.reduce(np.ceil(diff / bound - 1e-9), axis=axis, initial=0.0)
    return np.nan_to_num(steps).astype(int)


def _signed(a: np.ndarray, b: np.ndarray, rows) -> np.ndarray:
    """``b - a`` per attribute (rows first), the shorter way round for the angles in
    ``rows``."""
    return _wrap_rows(b - a, rows)


def _walk(s, e, d, b, idx, steps, angular, out=None):
    """Attributes (rows) of n stimuli (columns: start ``s``, end ``e``, ``d`` the signed
    change, ``b`` the bound of a step, one per row or one per element) after ``steps``
    steps, on rows whose stimulus is ``idx``: ``s`` moved ``b`` a step towards ``e``, and
    exactly ``e`` from the step it is within reach (``ceil(|d| / b)``); the angles (row
    indices ``angular``) kept in [-180, 180). Where ``d`` is NaN the attribute is not given:
    ``e`` (NaN). Written into ``out`` where given.

    Gathering with one index (``np.take``; ``mode="clip"``, as the indices are valid by
    construction and numpy buffers an ``out`` it must bounds-check) beats repeating each
    input, and one scratch buffer a fresh array per operation (fresh memory costs a page
    fault per 4 KiB)."""
    with np.errstate(invalid="ignore"):
        reach_at = np.ceil(np.abs(d) / b - 1e-9)
    reach_at[np.isnan(reach_at)] = 0
    moved = np.take(s, idx, axis=1, out=out, mode="clip")
    scratch = np.take(
        np.copysign(b, d)
        if np.ndim(b) and b.shape == d.shape
        else np.broadcast_to(np.copysign(b, d), d.shape),
        idx,
        axis=1,
    )
    scratch *= steps
    moved += scratch
    for r in angular:
        # only a stimulus whose way crosses the back (+-180) leaves the range on the way
        with np.errstate(invalid="ignore"):
            way_end = s[r] + d[r]
            cross = (way_end >= 180.0) | (way_end < -180.0)
        if cross.any():
            at = np.flatnonzero(cross[idx])
            moved[r, at] = (moved[r, at] + 180.0) % 360.0 - 180.0
    reached = steps >= np.take(reach_at, idx, axis=1, out=scratch, mode="clip")
    np.copyto(moved, np.take(e, idx, axis=1, out=scratch, mode="clip"), where=reached)
    return moved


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
    classic or synch-see). One pair of :func:`connect_many`."""
    table = SceneTable.of((ps, pe))
    return connect_many(
        table,
        np.array([[0, 1]]),
        alpha,
        mode=mode,
        team=team,
        half_angle=half_angle,
        synch_see=synch_see,
    )[0]


def connect_many(
    table: SceneTable,
    pairs,
    alpha: float = 0.05,
    *,
    mode: str = "absolute",
    team=None,
    half_angle: float | None = None,
    synch_see: bool = False,
) -> list[Connection]:
    """The connections of many (start, end) pairs of a table's problems at once: ``pairs``
    is an (P, 2) array of problem indices; ``team`` the observer's team, one for all or one
    per pair. Pair by pair equal to :func:`connectors`, in a fixed number of array
    operations whatever P is (only groups where several start and several end objects
    compete for one another are assigned one by one)."""
    if not 0 < alpha <= 1:
        raise ValueError(f"alpha must be in (0, 1], not {alpha}")
    if mode not in ("absolute", "relative"):
        raise ValueError(f"mode must be 'absolute' or 'relative', not {mode!r}")
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    P = len(pairs)
    if isinstance(team, str) or team is None:
        team = [team] * P
    own_all = np.array(
        [NO_TEAM if t is None else table.teams.get(t, -3) for t in team], dtype=np.int64
    )
    same = _equal_pairs(table, pairs)
    act = np.flatnonzero(~same)  # the pairs that need steps
    ia, ib = pairs[act, 0], pairs[act, 1]
    if half_angle is None:
        halves = np.array([visible_angle(w, synch_see) / 2.0 for w in WIDTHS])
        half = halves[table.view_width[ib]]
    else:
        half = np.full(len(act), float(half_angle))
    st = _stimuli(table, ia, ib, own_all[act], half, alpha, mode)
    body = _BodyWay.of(table, ia, ib, alpha, mode)
    K = np.maximum(np.maximum(st.n_steps(len(act)), body.steps), 1)
    values, present = st.rows(K)
    return _connections(table, pairs, same, st, K, values, present, body.rows(K))


def _equal_pairs(table: SceneTable, pairs: np.ndarray) -> np.ndarray:
    """Which pairs are of equal problems (no steps): the scenes compared only where the
    tables say they may be equal."""
    counts = np.diff(table.offsets)
    b0, b1 = table.body[pairs[:, 0]], table.body[pairs[:, 1]]
    body_eq = (b0 == b1) | (np.isnan(b0) & np.isnan(b1))
    maybe = (counts[pairs[:, 0]] == counts[pairs[:, 1]]) & body_eq.all(axis=1)
    same = np.zeros(len(pairs), dtype=bool)
    probs = table.problems
    for p in np.flatnonzero(maybe).tolist():
        i, j = pairs[p].tolist()
        same[p] = probs[i].scene == probs[j].scene
    return same


@attrs.frozen(eq=False)
class _Stimuli:
    """The stimuli of all pairs (matched, leaving, entering; by pair) and their ways: start
    ``S`` and end ``E`` values (rows attributes), the signed change, the bound of a step,
    when a leaver is gone and an entrant appears."""

    role: np.ndarray  # 0 matched, 1 leaving, 2 entering
    pair: np.ndarray
    srow: np.ndarray
    erow: np.ndarray
    S: np.ndarray
    E: np.ndarray
    signed: np.ndarray
    bound: np.ndarray
    relative: bool
    gone_at: np.ndarray
    appear: np.ndarray
    need: np.ndarray

    @property
    def offset(self) -> np.ndarray:
        return np.where(self.role == 2, self.appear, 0)

    def n_steps(self, n_pairs: int) -> np.ndarray:
        """Each pair's steps until its last stimulus has arrived or gone."""
        finish = np.where(self.role == 1, self.gone_at, self.need + self.offset)
        n_obj = np.zeros(n_pairs, dtype=int)
        np.maximum.at(n_obj, self.pair, finish)
        return n_obj

    def rows(self, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every (pair, stimulus, step) in one walk, stimulus by stimulus (each pair's block
        is (M, K), seen as (K, M) through a transposed view), so that row r belongs to
        stimulus idx[r]: the values (rows attributes) and whether shown. A stimulus' own
        step count is k, and k minus its appearance for entrants (0 when it appears, at the
        edge)."""
        Ks = K[self.pair]
        row0 = np.cumsum(Ks) - Ks
        idx = np.repeat(np.arange(len(Ks)), Ks)
        k = np.arange(len(idx), dtype=float)
        k -= (row0 - 1)[idx]
        offset = self.offset
        steps = k - offset[idx]
        np.maximum(steps, 0.0, out=steps)
        S, E, signed, bound = self.S, self.E, self.signed, self.bound
        # distance and direction for every row, the other attributes only for the stimuli
        # that have any (players, the ball; most objects are flags, whose other attributes
        # are not given): rows of ``values`` are attributes
        values = np.empty((len(ATTRS), len(idx)))
        _walk(S[:2], E[:2], signed[:2], bound[:2], idx, steps, [_DIR], out=values[:2])
        values[2:] = np.nan
        extra = ~np.isnan(signed[2:]).all(axis=0)
        if extra.any():
            at = np.flatnonzero(extra[idx])
            sub = (np.cumsum(extra) - 1)[idx[at]]  # index among the stimuli with extras
            bx = bound[2:, extra] if self.relative else bound[2:]
            values[2:, at] = _walk(
                S[2:, extra], E[2:, extra], signed[2:, extra], bx, sub, steps[at], _EXTRA_ANG
            )
        # shown from step lo to before step hi
        lo = np.where(self.role == 2, self.appear, 1)
        hi = np.where(self.role == 1, self.gone_at, np.iinfo(np.int64).max)
        present = (k >= lo[idx]) & (k < hi[idx])
        return values, present


def _stimuli(table, ia, ib, own, half, alpha, mode) -> _Stimuli:
    """Match the start and end objects of every pair and lay out each stimulus' way."""
    sa, sb = Side.of(table, ia, own), Side.of(table, ib, own)
    ma, mb, left, enter = match_objects(table, sa, sb)
    li, ei = np.flatnonzero(left), np.flatnonzero(enter)
    role = np.concatenate([np.zeros(len(ma), int), np.ones(len(li), int), np.full(len(ei), 2)])
    pair = np.concatenate([sa.pair[ma], sa.pair[li], sb.pair[ei]])
    srow = np.concatenate([sa.row[ma], sa.row[li], sb.row[ei]])
    erow = np.concatenate([sb.row[mb], sa.row[li], sb.row[ei]])
    typ = np.concatenate([sb.type[mb], sa.type[li], sb.type[ei]])
    pos = np.concatenate([sb.pos[mb], sa.pos[li], sb.pos[ei]])
    key = ((pair * 3 + role) * N_TYPES + typ) * (int(pos.max(initial=0)) + 1) + pos
    order = np.argsort(key)
    role, pair, srow, erow, typ = role[order], pair[order], srow[order], erow[order], typ[order]
    is_l, is_e = role == 1, role == 2
    # stimulus values attribute by attribute: rows are attributes, columns stimuli
    S = table.values[:, srow]
    E = table.values[:, erow]
    # an attribute given on one side only takes the end's presence from the first step
    S = np.where(np.isnan(S) != np.isnan(E), E, S)
    h = half[pair]
    if mode == "relative":
        per = np.abs(_signed(S, E, _ANG)) * alpha
        bound = np.maximum(np.where(np.isnan(per), 0.0, per), 1e-12)
    else:
        bound = step_bounds(alpha)[:, None]  # (A, 1): the same for every stimulus
    # leavers: their direction goes to one quantum beyond the nearest edge; close ones, and
    # ones already outside the cone (seen in a wider view), go at once
    s_dir, e_dir = S[_DIR], E[_DIR]  # views: writing them writes S and E
    close_left = is_l & (table.close[srow] | (np.abs(s_dir) > h))
    side = np.where(s_dir >= 0, 1.0, -1.0)
    e_dir[:] = np.where(is_l & ~close_left, side * (h + QUANTA[_DIR]), e_dir)
    # entrants: from the nearest edge inwards
    edge = np.where(e_dir >= 0, 1.0, -1.0) * h
    s_dir[:] = np.where(is_e & ~table.close[erow], edge, s_dir)
    if mode == "relative":
        moving = is_l | is_e
        bound[_DIR, moving] = np.maximum(
            np.abs(e_dir[moving] - s_dir[moving]) * alpha, QUANTA[_DIR]
        )
    signed = _signed(S, E, _ANG)  # NaN where not given
    need = _steps_to(np.abs(signed), bound, axis=0)
    # leavers: gone at the step their direction passes the edge
    cross = np.floor((h - np.abs(s_dir)) / bound[_DIR] + 1e-9).astype(int) + 1
    gone_at = np.where(close_left, 1, np.minimum(need, np.maximum(cross, 1)))
    appear = _appearances(pair * N_TYPES + typ, is_l, is_e, gone_at)
    return _Stimuli(
        role, pair, srow, erow, S, E, signed, bound, mode == "relative", gone_at, appear, need
    )


def _appearances(grp, is_l, is_e, gone_at) -> np.ndarray:
    """The step each entrant appears at: as the leavers of its group (pair and type) go,
    the first ones, in excess of the leavers, at step 1."""
    appear = np.ones(len(grp), dtype=int)
    lv = np.flatnonzero(is_l)
    lv = lv[np.lexsort((lv, gone_at[lv], grp[lv]))]  # by group, then when gone, then order
    en = np.flatnonzero(is_e)  # by group, then scene order
    if len(lv) and len(en):
        lg, eg = grp[lv], grp[en]
        l_first = np.searchsorted(lg, eg, "left")
        n_l = np.searchsorted(lg, eg, "right") - l_first
        e_first = np.searchsorted(eg, eg, "left")
        n_e = np.searchsorted(eg, eg, "right") - e_first
        q = np.arange(len(en)) - e_first - (n_e - np.minimum(n_e, n_l))
        swap = q >= 0
        appear[en[swap]] = gone_at[lv[l_first[swap] + q[swap]]]
    return appear


@attrs.frozen(eq=False)
class _BodyWay:
    """The body sense's way for every pair: start, end, signed change, bound of a step, and
    the steps it needs."""

    B0: np.ndarray
    B1: np.ndarray
    signed: np.ndarray
    bound: np.ndarray
    steps: np.ndarray

    @classmethod
    def of(cls, table, ia, ib, alpha, mode) -> _BodyWay:
        B0, B1 = table.body[ia], table.body[ib]
        B0 = np.where(np.isnan(B0) != np.isnan(B1), B1, B0)
        signed = _signed(B0.T, B1.T, _BODY_ANG).T
        diff = np.abs(signed)
        if mode == "relative":
            bound = np.maximum(diff * alpha, 1e-12)
        else:
            bound = np.broadcast_to(step_bounds(alpha, BODY_RANGES, BODY_QUANTA), B0.shape)
        return cls(B0, B1, signed, bound, _steps_to(diff, bound, axis=1))

    def rows(self, K: np.ndarray) -> np.ndarray:
        """The body sense at every step of every pair, pair after pair."""
        body0 = np.cumsum(K) - K
        bidx = np.repeat(np.arange(len(K)), K)
        kb = (np.arange(len(bidx)) - (body0 - 1)[bidx]).astype(float)
        return _walk(self.B0.T, self.B1.T, self.signed.T, self.bound.T, bidx, kb, _BODY_ANG).T


def _connections(table, pairs, same, st, K, values, present, body) -> list[Connection]:
    """Cut the walked rows into one :class:`Connection` per pair (views, no copies)."""
    probs = table.problems
    ident = np.where(st.role == 1, st.srow, st.erow)
    M = np.bincount(st.pair, minlength=len(K))
    stim0 = np.cumsum(M) - M
    KM = K * M
    block0 = np.cumsum(KM) - KM
    body0 = np.cumsum(K) - K
    out: list[Connection] = []
    empty_v = np.zeros((0, 0, len(ATTRS)))
    empty_p = np.zeros((0, 0), bool)
    empty_b = np.zeros((0, len(BODY_ATTRS)))
    nothing = np.zeros(0, dtype=np.int64)
    A = len(ATTRS)
    walked = zip(
        K.tolist(), M.tolist(), block0.tolist(), stim0.tolist(), body0.tolist(), strict=True
    )
    for p, (i, j) in enumerate(pairs.tolist()):
        if same[p]:
            out.append(Connection(table, nothing, empty_v, empty_p, empty_b, probs[i], probs[j]))
            continue
        kk, mm, b0, s0, o0 = next(walked)
        out.append(
            Connection(
                table,
                ident[s0 : s0 + mm],
                values[:, b0 : b0 + kk * mm].reshape(A, mm, kk).transpose(2, 1, 0),
                present[b0 : b0 + kk * mm].reshape(mm, kk).T,
                body[o0 : o0 + kk],
                probs[i],
                probs[j],
            )
        )
    return out
