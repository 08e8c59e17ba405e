"""The search's fixed layout of a scene: a slot for each named, non-player object (the
ball, the 2 goals, the 53 flags, the 4 lines) and the types counted beside them.

The search (:mod:`.search`), the store's index columns (:mod:`.index`) and the columns the
search reads (:mod:`.view`) all lay scenes out this way; this module is the one place it is
written down."""

from __future__ import annotations

import numpy as np

from ..cases.field import LANDMARKS
from .similarity import TYPE_WEIGHTS

__all__ = [
    "SLOTS",
    "SLOT_INDEX",
    "SLOT_TYPE",
    "SLOT_TYPES",
    "RESIDUAL_TYPES",
    "ALL_TYPES",
    "FLAG_XY",
    "TYPE_WEIGHT",
]

#: fixed slots for the named, non-player objects: the ball, the 2 goals, the 53 flags, 4 lines
SLOTS: tuple[tuple, ...] = (
    ("ball",),
    *[(lm.kind, *lm.marker) for lm in LANDMARKS],
    ("line", "l"),
    ("line", "r"),
    ("line", "t"),
    ("line", "b"),
)
#: a named object's (kind, *marker) -> its slot
SLOT_INDEX: dict[tuple, int] = {s: i for i, s in enumerate(SLOTS)}
#: each slot's type
SLOT_TYPE = np.array([s[0] for s in SLOTS])
#: the types that have slots, in the order ``index_counts`` counts them
SLOT_TYPES = ("ball", "goal", "flag", "line")
#: the types without slots (players), counted after the slot types
RESIDUAL_TYPES = ("teammate", "opponent", "unknown player")
#: every type of ``index_counts``, in its order
ALL_TYPES = (*SLOT_TYPES, *RESIDUAL_TYPES)
#: each landmark's field position if it is a flag (NaN for the goals)
FLAG_XY = np.array([(lm.x, lm.y) if lm.kind == "flag" else (np.nan, np.nan) for lm in LANDMARKS])
#: each of :data:`ALL_TYPES`' weight in the similarity
TYPE_WEIGHT = np.array([TYPE_WEIGHTS[t] for t in ALL_TYPES])
