"""A connecting sequence as arrays (:class:`Connection`), and the steps as problems in
the order rcssserver lists a see's objects."""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.field import LANDMARKS
from ..cases.problem import Problem
from ..cases.scene import Scene, SeenObject
from .stimuli import BODY_ATTRS, SceneTable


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
