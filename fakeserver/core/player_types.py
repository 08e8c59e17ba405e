"""The player types the fake server sends by default: the default type, then the
heterogeneous types of one real rcssserver 19 start.

rcssserver draws types 1..17 at random per start, so any fixed draw is as real as another and
keeps runs reproducible. The draw is package data (``data/player_types.json``), made from a
recorded start by ``data/make_player_types.py`` beside it; a sequence's observed game brings
its own types (``--as-observed``).
"""

from __future__ import annotations

import functools
import json
from importlib import resources

from ..protocol import PlayerType

__all__ = ["default_player_types", "recorded_player_types"]


@functools.cache
def recorded_player_types() -> tuple[PlayerType, ...]:
    """Types 1..17 as the recorded start sent them (read once)."""
    text = resources.files(__package__).joinpath("data/player_types.json").read_text("utf-8")
    return tuple(PlayerType.from_mapping(t) for t in json.loads(text)["player_types"])


def default_player_types(n: int) -> list[PlayerType]:
    """Player types 0..n-1: the default type, then the recorded ones (repeated past 17)."""
    recorded = recorded_player_types()
    types = [PlayerType.default(0)]
    for i in range(1, n):
        base = recorded[(i - 1) % len(recorded)]
        types.append(PlayerType((i, *base.values[1:])))
    return types
