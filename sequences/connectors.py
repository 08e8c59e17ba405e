"""Connecting sequences: the paper's Algorithm 1 (Floyd & Esfandiari 2009, section 5).

``connectors(Ps, Pe, alpha)`` walks from a start problem Ps to an end problem Pe in small
steps, so that an expert with a world model meets the problem of interest coming from a
situation it knows:

1. every stimulus of Ps is matched with one of the same type in Pe (the same object where
   both are identified, such as the same flag; the rest by assignment on their positions,
   :func:`_match` states the rule);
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

import math
import operator

import attrs
import numpy as np

from .field import LANDMARKS, visible_angle
from .problem import Problem
from .scene import Scene, SeenObject
from .similarity import CAP, _identity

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


_KIND_TYPE = {"ball": 0, "goal": 1, "flag": 2, "line": 3}  # the paper's types, TYPES order
_TEAMMATE, _OPPONENT, _UNKNOWN = 4, 5, 6
_N_TYPES = 7
_WIDTHS = ("narrow", "normal", "wide")
_getkey = operator.attrgetter("kind", "marker", "team", "unum", "close")
_getbody = operator.attrgetter(*BODY_ATTRS)


@attrs.frozen(eq=False)
class SceneTable:
    """Many problems' seen objects as columns: the form :func:`connect_many` works on.

    Building one walks every seen object once (about a microsecond each); a case base or a
    file of problems of interest is turned into one table once, and any number of
    connections between its problems are then computed without touching a Python object.
    Row r of the columns is ``objects[r]``; problem n owns rows ``offsets[n]:offsets[n+1]``.
    """

    problems: tuple[Problem, ...]
    objects: tuple[SeenObject, ...]
    offsets: np.ndarray  # (N + 1,) int
    kind_type: np.ndarray  # (R,) int: the paper's type for non-players, -1 for players
    ident: np.ndarray  # (R,) int: the interned identity, -1 where not fully seen
    team: np.ndarray  # (R,) int: the interned team name, -1 where not seen
    close: np.ndarray  # (R,) bool
    values: np.ndarray  # (A, R) float, attribute by attribute; NaN where not given
    xy: np.ndarray  # (R, 2): the position in the agent's frame the matching measures
    body: np.ndarray  # (N, B) float
    view_width: np.ndarray  # (N,) int: index in ("narrow", "normal", "wide")
    teams: dict  # team name -> id

    @classmethod
    def of(cls, problems) -> SceneTable:
        problems = tuple(problems)
        objects = tuple(o for p in problems for o in (p.scene.objects or ()))
        counts = np.fromiter(
            (len(p.scene.objects or ()) for p in problems), dtype=np.int64, count=len(problems)
        )
        offsets = np.zeros(len(problems) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        keys: dict = {}
        key_of = np.fromiter(
            (keys.setdefault(_getkey(o), len(keys)) for o in objects),
            dtype=np.int64,
            count=len(objects),
        )
        idents: dict = {}
        teams: dict = {}
        per_key = np.empty((len(keys), 4), dtype=np.int64)  # kind_type, ident, team, close
        for (kind, marker, team, unum, close), k in keys.items():
            # the similarity measure's rule of what names an object, by kind
            name = _identity(SeenObject(kind, marker, team, unum, close=close))
            ident = -1 if name is None else idents.setdefault((kind, name), len(idents))
            team_id = -1 if team is None else teams.setdefault(team, len(teams))
            per_key[k] = (-1 if kind == "player" else _KIND_TYPE[kind], ident, team_id, close)
        cols = per_key[key_of] if len(objects) else np.zeros((0, 4), dtype=np.int64)
        # one list per attribute, in ATTRS order (a comprehension with plain attribute access
        # is the fastest way out of a slotted class; None becomes NaN)
        values = np.array(
            [
                [o.dist for o in objects],
                [o.dir for o in objects],
                [o.dist_chg for o in objects],
                [o.dir_chg for o in objects],
                [o.body for o in objects],
                [o.head for o in objects],
                [o.point_dir for o in objects],
            ],
            dtype=float,
        ).reshape(len(ATTRS), len(objects))
        d = np.where(np.isnan(values[0]), CAP, values[0])
        a = np.radians(values[1])
        xy = np.stack([d * np.cos(a), d * np.sin(a)], axis=1)
        body = np.array([_getbody(p.scene.body) for p in problems], dtype=float).reshape(
            len(problems), len(BODY_ATTRS)
        )
        widths = np.array([_WIDTHS.index(p.scene.body.view_width) for p in problems], dtype=int)
        return cls(
            problems,
            objects,
            offsets,
            cols[:, 0],
            cols[:, 1],
            cols[:, 2],
            cols[:, 3].astype(bool),
            values,
            xy,
            body,
            widths,
            teams,
        )

    def __len__(self) -> int:
        return len(self.problems)


def _segments(starts: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """The ranges ``starts[i] : starts[i] + lens[i]``, concatenated."""
    shift = np.cumsum(lens) - lens - starts
    return np.arange(int(lens.sum()), dtype=np.int64) - np.repeat(shift, lens)


def _ranks(groups: np.ndarray) -> np.ndarray:
    """Each element's rank among the equal ``groups`` before it (in the given order)."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    first = np.ones(len(g), dtype=bool)
    first[1:] = g[1:] != g[:-1]
    start = np.maximum.accumulate(np.where(first, np.arange(len(g)), 0))
    ranks = np.empty(len(g), dtype=np.int64)
    ranks[order] = np.arange(len(g)) - start
    return ranks


def _cross(ga: np.ndarray, gb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (i, j) with ``ga[i] == gb[j]``, j in its order for each i."""
    order = np.argsort(gb, kind="stable")
    sb = gb[order]
    lo = np.searchsorted(sb, ga, "left")
    n = np.searchsorted(sb, ga, "right") - lo
    return np.repeat(np.arange(len(ga)), n), order[_segments(lo, n)]


@attrs.frozen
class _Side:
    """The seen objects of one side (start or end) of every pair, concatenated."""

    pair: np.ndarray  # the pair each belongs to
    row: np.ndarray  # its row in the table
    pos: np.ndarray  # its place in its scene
    type: np.ndarray  # its paper type for the pair's observer

    @classmethod
    def of(cls, table: SceneTable, scenes: np.ndarray, own: np.ndarray) -> _Side:
        starts = table.offsets[scenes]
        lens = table.offsets[scenes + 1] - starts
        row = _segments(starts, lens)
        pair = np.repeat(np.arange(len(scenes)), lens)
        pos = row - np.repeat(starts, lens)
        kt = table.kind_type[row]
        team = table.team[row]
        mine = own[pair]
        player = np.where(
            (team < 0) | (mine == _NO_TEAM), _UNKNOWN, np.where(team == mine, _TEAMMATE, _OPPONENT)
        )
        return cls(pair, row, pos, np.where(kt >= 0, kt, player))


_NO_TEAM = -2  # an observer whose team is not known


def _match(table: SceneTable, a: _Side, b: _Side):
    """The matching of every pair at once: (a index, b index) of the matched objects, and
    the masks of unmatched start and end objects.

    Within each type: objects with the same identity first (the k-th of an identity in the
    start scene with the k-th in the end scene); then, among the rest, a pair may join an
    unidentified object with any other of its type (both close or neither, unless players),
    and the pairs chosen are the assignment with the most pairs and the least total distance
    (scipy's ``linear_sum_assignment``); where only one start or one end object could pair,
    that is its nearest candidate, the first in scene order at a tie."""
    ida, idb = table.ident[a.row], table.ident[b.row]
    n_ident = int(max(ida.max(initial=-1), idb.max(initial=-1))) + 2
    ka = a.pair * n_ident + ida
    kb = b.pair * n_ident + idb
    ra, rb = _ranks(ka), _ranks(kb)
    n_occ = int(max(ra.max(initial=0), rb.max(initial=0))) + 1
    known_a, known_b = np.flatnonzero(ida >= 0), np.flatnonzero(idb >= 0)
    _, ia, ib = np.intersect1d(
        ka[known_a] * n_occ + ra[known_a],
        kb[known_b] * n_occ + rb[known_b],
        assume_unique=True,
        return_indices=True,
    )
    pa, pb = [known_a[ia]], [known_b[ib]]
    rest_a = np.ones(len(a.row), dtype=bool)
    rest_b = np.ones(len(b.row), dtype=bool)
    rest_a[pa[0]] = False
    rest_b[pb[0]] = False
    # candidate pairs among the rest: unidentified x any, identified x unidentified
    ga = a.pair * _N_TYPES + a.type
    gb = b.pair * _N_TYPES + b.type
    ua, ia_ = np.flatnonzero(rest_a & (ida < 0)), np.flatnonzero(rest_a & (ida >= 0))
    ub, rb_ = np.flatnonzero(rest_b & (idb < 0)), np.flatnonzero(rest_b)
    e1a, e1b = _cross(ga[ua], gb[rb_])
    e2a, e2b = _cross(ga[ia_], gb[ub])
    ea = np.concatenate([ua[e1a], ia_[e2a]])
    eb = np.concatenate([rb_[e1b], ub[e2b]])
    ok = (table.close[a.row[ea]] == table.close[b.row[eb]]) | (a.type[ea] >= _TEAMMATE)
    ea, eb = ea[ok], eb[ok]
    if len(ea):
        by_group = np.argsort(ga[ea], kind="stable")
        ea, eb = ea[by_group], eb[by_group]
        g = ga[ea]
        cost = np.hypot(*(table.xy[a.row[ea]] - table.xy[b.row[eb]]).T)
        starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        # a group is simple when one start or one end object has all its candidates
        lone = (np.minimum.reduceat(ea, starts) == np.maximum.reduceat(ea, starts)) | (
            np.minimum.reduceat(eb, starts) == np.maximum.reduceat(eb, starts)
        )
        sizes = np.diff(np.r_[starts, len(g)])
        simple = np.repeat(lone, sizes)
        s = np.flatnonzero(simple)
        order = s[np.lexsort((b.pos[eb[s]], a.pos[ea[s]], cost[s], g[s]))]
        first = np.ones(len(order), dtype=bool)
        first[1:] = g[order[1:]] != g[order[:-1]]
        pa.append(ea[order[first]])
        pb.append(eb[order[first]])
        hard = np.flatnonzero(~simple)  # still by group
        if len(hard):
            from scipy.optimize import linear_sum_assignment

            hg = g[hard]
            h_starts = np.flatnonzero(np.r_[True, hg[1:] != hg[:-1]])
            h_ends = np.r_[h_starts[1:], len(hard)]
            ua, la, fa, na = _local_index(hg, ea[hard])
            ub, lb, fb, nb = _local_index(hg, eb[hard])
            hc = cost[hard]
            spans = zip(h_starts.tolist(), h_ends.tolist(), na.tolist(), nb.tolist(), strict=True)
            for n, (lo, hi, rows, cols) in enumerate(spans):
                r_idx, c_idx = la[lo:hi], lb[lo:hi]
                m = np.full((rows, cols), 1e9)
                m[r_idx, c_idx] = hc[lo:hi]
                allowed = np.zeros((rows, cols), dtype=bool)
                allowed[r_idx, c_idx] = True
                r, c = linear_sum_assignment(m)
                keep = allowed[r, c]
                pa.append(ua[fa[n] + r[keep]])
                pb.append(ub[fb[n] + c[keep]])
    pa_, pb_ = np.concatenate(pa), np.concatenate(pb)
    rest_a[pa_] = False
    rest_b[pb_] = False
    return pa_, pb_, rest_a, rest_b


def _local_index(g: np.ndarray, member: np.ndarray):
    """For elements sorted by group ``g``: the distinct ``member`` values of all groups (by
    group, ascending), each element's index among its group's distinct values, where each
    group's distinct values begin, and how many each group has."""
    span = int(member.max()) + 1
    uniq, inv = np.unique(g.astype(np.int64) * span + member, return_inverse=True)
    ug = uniq // span
    first = np.searchsorted(ug, ug, "left")
    group_first = first[np.r_[True, ug[1:] != ug[:-1]]]
    counts = np.diff(np.r_[group_first, len(uniq)])
    return uniq % span, (np.arange(len(uniq)) - first)[inv], group_first, counts


@attrs.frozen(eq=False)
class Connection:
    """A connecting sequence as arrays (steps 1..K; the last step equals Pe)."""

    table: SceneTable
    rows: np.ndarray  # (M,) the table row naming each stimulus m (its end, or its start)
    values: np.ndarray  # (K, M, A) float, NaN where an attribute is not given
    present: np.ndarray  # (K, M) bool
    body: np.ndarray  # (K, B) float
    start: Problem
    end: Problem

    @property
    def objects(self) -> tuple[SeenObject, ...]:
        """The identity of each stimulus m, as the seen object it starts or ends as."""
        objs = self.table.objects
        return tuple(objs[r] for r in self.rows.tolist())

    def __len__(self) -> int:
        return self.values.shape[0]

    def problems(self, role: str = "connecting") -> list[Problem]:
        """The steps as problems, objects in the order rcssserver lists them; the last is Pe
        itself (its role kept)."""
        out = []
        n = len(self)
        objects = self.objects
        order = sorted(range(len(objects)), key=lambda m: _see_order(objects[m]))
        values, present = self.values.tolist(), self.present.tolist()
        for k in range(n - 1):
            objs = []
            row, shown = values[k], present[k]
            for m in order:
                if shown[m]:
                    o = objects[m]
                    v = [None if x != x else x for x in row[m]]  # NaN: not given
                    if v[1] is None:
                        v[1] = 0.0
                    # the fields after the identity are ATTRS, in order, then the action
                    objs.append(
                        SeenObject(
                            o.kind, o.marker, o.team, o.unum, o.goalie, o.close, *v, o.action
                        )
                    )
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
        [_NO_TEAM if t is None else table.teams.get(t, -3) for t in team], dtype=np.int64
    )
    # equal problems need no steps: compare the scenes only where the tables say they may be
    counts = np.diff(table.offsets)
    body_eq = (table.body[pairs[:, 0]] == table.body[pairs[:, 1]]) | (
        np.isnan(table.body[pairs[:, 0]]) & np.isnan(table.body[pairs[:, 1]])
    )
    maybe = (counts[pairs[:, 0]] == counts[pairs[:, 1]]) & body_eq.all(axis=1)
    same = np.zeros(P, dtype=bool)
    probs = table.problems
    for p in np.flatnonzero(maybe).tolist():
        i, j = pairs[p].tolist()
        same[p] = probs[i].scene == probs[j].scene
    act = np.flatnonzero(~same)  # the pairs that need steps
    ia, ib = pairs[act, 0], pairs[act, 1]
    own = own_all[act]
    if half_angle is None:
        halves = np.array([visible_angle(w, synch_see) / 2.0 for w in _WIDTHS])
        half = halves[table.view_width[ib]]
    else:
        half = np.full(len(act), float(half_angle))
    sa, sb = _Side.of(table, ia, own), _Side.of(table, ib, own)
    ma, mb, left, enter = _match(table, sa, sb)

    # the stimuli of all pairs: matched, leaving, entering; by pair
    li, ei = np.flatnonzero(left), np.flatnonzero(enter)
    role = np.concatenate([np.zeros(len(ma), int), np.ones(len(li), int), np.full(len(ei), 2)])
    pair = np.concatenate([sa.pair[ma], sa.pair[li], sb.pair[ei]])
    srow = np.concatenate([sa.row[ma], sa.row[li], sb.row[ei]])
    erow = np.concatenate([sb.row[mb], sa.row[li], sb.row[ei]])
    typ = np.concatenate([sb.type[mb], sa.type[li], sb.type[ei]])
    pos = np.concatenate([sb.pos[mb], sa.pos[li], sb.pos[ei]])
    key = ((pair * 3 + role) * _N_TYPES + typ) * (int(pos.max(initial=0)) + 1) + pos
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
    diff = np.abs(signed)
    need = _steps_to(diff, bound, axis=0)
    # leavers: gone at the step their direction passes the edge
    cross = np.floor((h - np.abs(s_dir)) / bound[_DIR] + 1e-9).astype(int) + 1
    gone_at = np.where(close_left, 1, np.minimum(need, np.maximum(cross, 1)))
    # entrants appear as leavers of their type go (the first ones, in excess, at step 1)
    appear = np.ones(len(role), dtype=int)
    grp = pair * _N_TYPES + typ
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
    offset = np.where(is_e, appear, 0)
    finish = np.where(is_l, gone_at, need + offset)
    n_obj = np.zeros(len(act), dtype=int)
    np.maximum.at(n_obj, pair, finish)

    B0, B1 = table.body[ia], table.body[ib]
    B0 = np.where(np.isnan(B0) != np.isnan(B1), B1, B0)
    bsigned = _signed(B0.T, B1.T, _BODY_ANG).T
    bdiff = np.abs(bsigned)
    if mode == "relative":
        bbound = np.maximum(bdiff * alpha, 1e-12)
    else:
        bbound = np.broadcast_to(step_bounds(alpha, BODY_RANGES, BODY_QUANTA), B0.shape)
    K = np.maximum(np.maximum(n_obj, _steps_to(bdiff, bbound, axis=1)), 1)
    M = np.bincount(pair, minlength=len(act))
    stim0 = np.cumsum(M) - M

    # every (pair, stimulus, step) in one walk, stimulus by stimulus (each pair's block is
    # (M, K), seen as (K, M) through a transposed view), so that row r belongs to stimulus
    # idx[r]. A stimulus' own step count is k, and k minus its appearance for entrants (0
    # when it appears, at the edge)
    Ks = K[pair]
    row0 = np.cumsum(Ks) - Ks
    idx = np.repeat(np.arange(len(Ks)), Ks)
    k = np.arange(len(idx), dtype=float)
    k -= (row0 - 1)[idx]
    steps = k - offset[idx]
    np.maximum(steps, 0.0, out=steps)
    # distance and direction for every row, the other attributes only for the stimuli that
    # have any (players, the ball; most objects are flags, whose other attributes are not
    # given): rows of ``values`` are attributes
    values = np.empty((len(ATTRS), len(idx)))
    _walk(S[:2], E[:2], signed[:2], bound[:2], idx, steps, [_DIR], out=values[:2])
    values[2:] = np.nan
    extra = ~np.isnan(signed[2:]).all(axis=0)
    if extra.any():
        at = np.flatnonzero(extra[idx])
        sub = (np.cumsum(extra) - 1)[idx[at]]  # index among the stimuli with extras
        bx = bound[2:, extra] if mode == "relative" else bound[2:]
        values[2:, at] = _walk(
            S[2:, extra], E[2:, extra], signed[2:, extra], bx, sub, steps[at], _EXTRA_ANG
        )
    # shown from step lo to before step hi
    lo = np.where(is_e, appear, 1)
    hi = np.where(is_l, gone_at, np.iinfo(np.int64).max)
    present = (k >= lo[idx]) & (k < hi[idx])

    body0 = np.cumsum(K) - K
    bidx = np.repeat(np.arange(len(K)), K)
    kb = (np.arange(len(bidx)) - (body0 - 1)[bidx]).astype(float)
    body = _walk(B0.T, B1.T, bsigned.T, bbound.T, bidx, kb, _BODY_ANG).T

    ident = np.where(role == 1, srow, erow)
    out: list[Connection] = []
    empty_v = np.zeros((0, 0, len(ATTRS)))
    empty_p = np.zeros((0, 0), bool)
    empty_b = np.zeros((0, len(BODY_ATTRS)))
    nothing = np.zeros(0, dtype=np.int64)
    n = 0
    A = len(ATTRS)
    KM = K * M
    block0 = np.cumsum(KM) - KM
    Kl, Ml, b0l, s0l, body0l = (
        K.tolist(),
        M.tolist(),
        block0.tolist(),
        stim0.tolist(),
        body0.tolist(),
    )
    for p, (i, j) in enumerate(pairs.tolist()):
        if same[p]:
            out.append(Connection(table, nothing, empty_v, empty_p, empty_b, probs[i], probs[j]))
            continue
        kk, mm, b0, s0, o0 = Kl[n], Ml[n], b0l[n], s0l[n], body0l[n]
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
        n += 1
    return out
