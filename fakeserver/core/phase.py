"""Locking the daemon's cycle phase to an agent's own timer, sans-IO.

Agents of the CMUnited lineage (ORCA) do not answer when a message arrives: they act on a
timer of their own (ORCA: every 20 ms), so which cycle an answer lands in, and which stimulus
it answers, depends on where the server's cycle starts against that timer. In the recorded
game that phase was whatever it was; the recording keeps it as each cycle's
``answer_offset_ms`` (the first body command's arrival after the sense_body). Presented
again, the agent's timer has a phase of its own (ORCA's starts when the process does).

:class:`PhaseLock` compares, cycle by cycle, when the agent answered after the daemon's
sense_body with when it answered in the recording, and asks the shell to start the next cycle
later (or sooner) by the median difference. Locking is tried, not assumed: after a shift the
agent's offsets must move by it (a move of a quarter to a half of it is asked again, with a
probe twice as large); an agent that answers on arrival (its offset does not depend on the
phase: helios-base, the stub agents) is left alone from then on.

Once locked it keeps tracking: the last ``track`` differences (each moved by the shifts made
since it was taken), their median corrected as soon as it is ``track_shift_ms`` off. Some
agents' behaviour hangs on a fraction of a millisecond: ORCA, recorded, got a play_on 0.4 ms
before one of its ticks and, because of it, stood still for 101 cycles; a lock that stopped at
half a millisecond drew that silence in some runs and not in others.
"""

from __future__ import annotations

import enum

import attrs
import numpy as np

__all__ = ["PhaseLock", "LockState"]


class LockState(enum.StrEnum):
    """Where a :class:`PhaseLock` stands (a str: logs and tests read its value)."""

    LOCKING = "locking"
    LOCKED = "locked"
    OFF = "off"


@attrs.define
class PhaseLock:
    #: pairs (live, recorded) per decision
    window: int = 12
    #: the first shift needs a median at least this large (ms); once a shift has moved the
    #: agent's offsets as asked, corrections down to ``fine_shift_ms`` follow
    min_shift_ms: float = 1.0
    fine_shift_ms: float = 0.5
    #: a window whose middle half spreads wider says nothing steady (ms)
    max_spread_ms: float = 2.5
    #: the largest shift at once (ms): a lock is a correction, not a new schedule
    max_shift_ms: float = 50.0
    #: locked: the differences tracked, and the median that is corrected (ms); a tracking
    #: step is at most ``track_max_ms``
    track: int = 60
    track_shift_ms: float = 0.1
    track_max_ms: float = 2.0
    #: a shift that moved the offsets by a quarter to a half of it says neither: it is
    #: asked again (a probe twice as large), this many times at most (then the lock is off)
    max_probes: int = 3
    #: locking; locked (the last shift moved the offsets as asked); off (they did not move:
    #: the agent answers on arrival)
    state: LockState = LockState.LOCKING
    shifts: list = attrs.Factory(list)  # every shift made (ms)
    _diffs: list = attrs.Factory(list)
    _expect: float | None = None  # the median the last shift should have brought
    _history: list = attrs.Factory(list)  # locked: the last ``track`` differences
    _probes: int = 0  # shifts asked again

    def add(self, live_ms: float, recorded_ms: float) -> float:
        """One cycle's first answer: ``live_ms`` after the daemon's sense_body,
        ``recorded_ms`` after the recorded one. Returns the shift of the next cycle start in
        ms (positive: later), 0.0 for none."""
        if self.state is LockState.OFF:
            return 0.0
        self._diffs.append(live_ms - recorded_ms)
        if len(self._diffs) < self.window:
            return 0.0
        if self.state is LockState.LOCKED and self._expect is None:
            return self._track()
        d = np.asarray(self._diffs)
        self._diffs.clear()
        q25, med, q75 = (float(x) for x in np.quantile(d, (0.25, 0.5, 0.75)))
        if q75 - q25 > self.max_spread_ms:
            return 0.0
        if self._expect is not None and self.state is LockState.LOCKING:
            asked = self.shifts[-1]
            moved = self._expect + asked - med  # how far the shift moved the offsets
            if abs(moved - asked) <= 0.5 * abs(asked):
                self.state = LockState.LOCKED
            elif abs(moved) <= 0.25 * abs(asked) or self._probes >= self.max_probes:
                self.state = LockState.OFF  # the answers follow the messages, not the phase
                return 0.0
            else:  # moved, but by less than half of it: the jitter's doing? ask again
                self._probes += 1
        self._expect = None
        if self.state is LockState.LOCKED:
            self._history = [float(x) for x in d]
        if self.state is LockState.LOCKED and abs(med) < self.fine_shift_ms:
            return 0.0
        if self.state is LockState.LOCKING and abs(med) < self.min_shift_ms:
            # too near to tell a timer from an agent that answers on arrival: probe with a
            # shift of the first size (twice as large each time it is asked again), and see
            # whether the answers follow it
            shift = self.min_shift_ms * 2.0**self._probes
            self.shifts.append(shift)
            self._expect = med - shift
            return shift
        shift = float(np.clip(med, -self.max_shift_ms, self.max_shift_ms))
        self.shifts.append(shift)
        self._expect = med - shift
        self._history = []
        return shift

    def _track(self) -> float:
        """Locked: the median of the last ``track`` differences, corrected when it is off by
        ``track_shift_ms`` or more (the differences kept move by the shift)."""
        self._history = (self._history + self._diffs)[-self.track :]
        self._diffs.clear()
        h = np.asarray(self._history)
        q25, med, q75 = (float(x) for x in np.quantile(h, (0.25, 0.5, 0.75)))
        if q75 - q25 > self.max_spread_ms or abs(med) < self.track_shift_ms:
            return 0.0
        shift = float(np.clip(med, -self.track_max_ms, self.track_max_ms))
        self.shifts.append(shift)
        # a cycle started ``shift`` later draws the answer ``shift`` sooner after it
        self._history = [x - shift for x in self._history]
        return shift
