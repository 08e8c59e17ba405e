"""When things happen within cycles: rcssserver's timers as pure functions (no clock here:
every function takes the cycle and returns offsets).

Real-time mode (``StandardTimer``): 10 ms ticks; a simulation step and a sense_body every
``simulator_step`` (100 ms); a classic visual check every ``send_step / 4`` = 37.5 ms, each on
the first 10 ms tick at or after its time; a player sends a see every ``interval`` checks (2,
4, 8 for narrow, normal, wide; halved for low quality), which gives the recorded 75 / 150 /
300 ms periods. Synch-see players (v18+, or after ``(synch_see)``) get their see right after
the sense_body every 1, 2 or 3 cycles.

Cycle boundaries are computed from one start time (``start + k * step``) so that no error
accumulates.
"""

from __future__ import annotations

import math

import attrs

__all__ = [
    "classic_see_offsets",
    "classic_interval",
    "synch_interval",
    "visual_checks_in_cycle",
    "ViewClock",
]

TICK_MS = 10.0


def classic_interval(view_width: str, view_quality: str) -> int:
    """Visual checks between two sees in classic mode (``Player::change_view``)."""
    base = {"narrow": 2, "normal": 4, "wide": 8}[view_width]
    return max(1, base // 2) if view_quality == "low" else base


def synch_interval(view_width: str) -> int:
    """Cycles between two sees in synch-see mode."""
    return {"narrow": 1, "normal": 2, "wide": 3}[view_width]


def visual_checks_in_cycle(
    cycle: int, step_ms: float = 100.0, check_ms: float = 37.5
) -> list[float]:
    """Offsets (ms from the cycle's start) of the classic visual checks in ``cycle``, each on
    the first 10 ms tick at or after ``n * check_ms`` (``n`` counted from the server start)."""
    start = cycle * step_ms
    end = start + step_ms
    first = math.ceil(start / check_ms - 1e-9)
    out = []
    n = first
    while True:
        t = math.ceil(n * check_ms / TICK_MS - 1e-9) * TICK_MS
        if t >= end:
            break
        if t >= start:
            out.append(t - start)
        n += 1
    return out



@attrs.define
class ViewClock:
    """One player's see schedule, following its view mode as rcssserver does
    (``VisualSenderPlayerV1::sendVisual``: a counter of checks, reset at each see)."""

    count: int = 0
    synch_count: int = 0

    def classic_due(self, view_width: str, view_quality: str) -> bool:
        """One visual check: is a see due now?"""
        self.count += 1
        if self.count >= classic_interval(view_width, view_quality):
            self.count = 0
            return True
        return False

    def synch_due(self, view_width: str) -> bool:
        """One cycle in synch-see mode: is a see due right after this sense_body?"""
        self.synch_count += 1
        if self.synch_count >= synch_interval(view_width):
            self.synch_count = 0
            return True
        return False

    def sees_in_cycle(
        self, cycle: int, synch_see: bool, view_width: str, view_quality: str
    ) -> list[float]:
        """The offsets (ms) at which this player gets a see in ``cycle``."""
        if synch_see:
            return [0.0] if self.synch_due(view_width) else []
        return [
            t for t in visual_checks_in_cycle(cycle) if self.classic_due(view_width, view_quality)
        ]


def classic_see_offsets(
    has_see: list[bool], views: list[tuple[str, str]]
) -> list[float | None]:
    """When in each cycle a classic see came, by rcssserver's rule, for a trace that says
    which cycles had a see but not when (``.lsf``).

    ``has_see[j]`` and ``views[j]`` (view width and quality, from the cycle's sense_body) for
    consecutive cycles j. The server's visual checks fall on a 300 ms pattern (8 checks over
    3 cycles) and a player's see comes every ``classic_interval`` checks, so the schedule is
    fixed by two unknowns: which cycle of the pattern the trace starts in, and how many
    checks the player's counter had. Every such phase is simulated with
    :class:`ViewClock` and the one that puts the sees in the cycles the trace has them in
    (the most of them) gives the offsets: the last see of each cycle (the one a case keeps),
    None in a cycle without one."""
    n = len(has_see)
    if n == 0:
        return []
    best: tuple[int, list] | None = None
    for start in range(3):
        checks = [visual_checks_in_cycle(start + j) for j in range(3)]
        longest = max(classic_interval(w, q) for w, q in views) if views else 8
        for count in range(longest):
            clock = ViewClock(count=count)
            offsets: list[float | None] = []
            score = 0
            for j in range(n):
                width, quality = views[j]
                due = [t for t in checks[j % 3] if clock.classic_due(width, quality)]
                offsets.append(due[-1] if due else None)
                score += bool(due) == has_see[j]
            if best is None or score > best[0]:
                best = (score, offsets)
            if score == n:
                return [o if s else None for o, s in zip(offsets, has_see, strict=True)]
    return [o if s else None for o, s in zip(best[1], has_see, strict=True)]
