"""Many problems' seen objects as columns (:class:`SceneTable`), and matching the objects of
a start scene with those of an end scene for all pairs at once (:func:`match_objects`): by identity
first, then by the paper's assignment rule, only groups where several objects compete for one
another one by one. The form :func:`~.connectors.connect_many` works on."""

from __future__ import annotations

import operator

import attrs
import numpy as np

from ..cases.problem import Problem
from ..cases.scene import SeenObject
from ..store.similarity import CAP, identity

#: a seen object's attributes and a body's, the order of every table's rows
ATTRS = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
BODY_ATTRS = ("stamina", "effort", "capacity", "speed", "speed_dir", "head_angle")

_KIND_TYPE = {"ball": 0, "goal": 1, "flag": 2, "line": 3}  # the paper's types, TYPES order
_TEAMMATE, _OPPONENT, _UNKNOWN = 4, 5, 6
N_TYPES = 7
WIDTHS = ("narrow", "normal", "wide")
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
            name = identity(SeenObject(kind, marker, team, unum, close=close))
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
        widths = np.array([WIDTHS.index(p.scene.body.view_width) for p in problems], dtype=int)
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
class Side:
    """The seen objects of one side (start or end) of every pair, concatenated."""

    pair: np.ndarray  # the pair each belongs to
    row: np.ndarray  # its row in the table
    pos: np.ndarray  # its place in its scene
    type: np.ndarray  # its paper type for the pair's observer

    @classmethod
    def of(cls, table: SceneTable, scenes: np.ndarray, own: np.ndarray) -> Side:
        starts = table.offsets[scenes]
        lens = table.offsets[scenes + 1] - starts
        row = _segments(starts, lens)
        pair = np.repeat(np.arange(len(scenes)), lens)
        pos = row - np.repeat(starts, lens)
        kt = table.kind_type[row]
        team = table.team[row]
        mine = own[pair]
        player = np.where(
            (team < 0) | (mine == NO_TEAM), _UNKNOWN, np.where(team == mine, _TEAMMATE, _OPPONENT)
        )
        return cls(pair, row, pos, np.where(kt >= 0, kt, player))


NO_TEAM = -2  # an observer whose team is not known


def match_objects(table: SceneTable, a: Side, b: Side):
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
    ga = a.pair * N_TYPES + a.type
    gb = b.pair * N_TYPES + b.type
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
            ha, hb = _assign(g[hard], ea[hard], eb[hard], cost[hard])
            pa += ha
            pb += hb
    pa_, pb_ = np.concatenate(pa), np.concatenate(pb)
    rest_a[pa_] = False
    rest_b[pb_] = False
    return pa_, pb_, rest_a, rest_b


def _assign(hg, ea, eb, hc):
    """The pairs of the groups where several start and several end objects compete (the
    candidates sorted by group ``hg``, costs ``hc``): each group's assignment with the most
    pairs and the least total distance, as lists of (a index, b index) arrays."""
    from scipy.optimize import linear_sum_assignment

    h_starts = np.flatnonzero(np.r_[True, hg[1:] != hg[:-1]])
    h_ends = np.r_[h_starts[1:], len(hg)]
    ua, la, fa, na = _local_index(hg, ea)
    ub, lb, fb, nb = _local_index(hg, eb)
    pa, pb = [], []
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
    return pa, pb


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
