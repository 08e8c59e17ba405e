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
agent's offsets must move by it; an agent that answers on arrival (its offset does not depend
on the phase: helios-base, the stub agents) is left alone from then on.
"""

from __future__ import annotations

import attrs
import numpy as np

__all__ = ["PhaseLock"]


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
    #: "locking", "locked" (the last shift moved the offsets as asked) or "off" (they did not
    #: move: the agent answers on arrival)
    state: str = "locking"
    shifts: list = attrs.Factory(list)  # every shift made (ms)
    _diffs: list = attrs.Factory(list)
    _expect: float | None = None  # the median the last shift should have brought

    def add(self, live_ms: float, recorded_ms: float) -> float:
        """One cycle's first answer: ``live_ms`` after the daemon's sense_body,
        ``recorded_ms`` after the recorded one. Returns the shift of the next cycle start in
        ms (positive: later), 0.0 for none."""
        if self.state == "off":
            return 0.0
        self._diffs.append(live_ms - recorded_ms)
        if len(self._diffs) < self.window:
            return 0.0
        d = np.asarray(self._diffs)
        self._diffs.clear()
        q25, med, q75 = (float(x) for x in np.quantile(d, (0.25, 0.5, 0.75)))
        if q75 - q25 > self.max_spread_ms:
            return 0.0
        if self._expect is not None and self.state == "locking":
            if abs(med - self._expect) > 0.5 * abs(self.shifts[-1]):
                self.state = "off"  # the answers follow the messages, not the phase
                return 0.0
            self.state = "locked"
        self._expect = None
        if abs(med) < (self.fine_shift_ms if self.state == "locked" else self.min_shift_ms):
            return 0.0
        shift = float(np.clip(med, -self.max_shift_ms, self.max_shift_ms))
        self.shifts.append(shift)
        self._expect = med - shift
        return shift
