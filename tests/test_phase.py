"""The cycle phase lock (fakeserver.core.phase) with simulated agents: one that acts on its
own 20 ms timer (its answer's offset after the sense_body depends on where the cycle starts),
one that answers on arrival (it does not)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.core.phase import PhaseLock


def timer_agent_offset(cycle_start_ms: float, timer_phase_ms: float, period_ms: float = 20.0) -> float:
    """When a timer agent answers after a sense_body at ``cycle_start_ms``: at its first tick."""
    return (timer_phase_ms - cycle_start_ms) % period_ms


def run(lock: PhaseLock, agent, recorded_phase: float, live_phase: float, cycles: int = 300, jitter=0.3, seed=0):
    """Recorded offsets come from the agent's timer at ``recorded_phase``; live ones at
    ``live_phase``, with the daemon's cycle starts shifted as the lock asks."""
    rng = np.random.default_rng(seed)
    start, offsets = 0.0, []
    for k in range(cycles):
        recorded = agent(k * 101.0, recorded_phase)
        live = agent(start, live_phase) + rng.normal(0, jitter)
        offsets.append(live - recorded)
        start += 101.0 + lock.add(live, recorded)
    return np.asarray(offsets)


@given(recorded=st.floats(0, 20), live=st.floats(0, 20))
@settings(max_examples=50, deadline=None)
def test_a_timer_agent_is_brought_to_its_recorded_phase(recorded, live):
    lock = PhaseLock()
    diffs = run(lock, timer_agent_offset, recorded, live)
    tail = diffs[-100:]
    # within the jitter, or a whole period apart at the wrap (the same tick, the next cycle)
    near = np.minimum(np.abs(tail), np.abs(np.abs(tail) - 20.0))
    assert np.median(near) < lock.min_shift_ms + 0.3  # what is left is below the first shift
    assert lock.state in ("locked", "locking")


def test_an_agent_that_answers_on_arrival_is_left_alone():
    lock = PhaseLock()
    # it answers 3 ms after each sense_body, wherever the cycle starts; it did in 1 ms when recorded
    diffs = run(lock, lambda start, answer_after: answer_after, 1.0, 3.0)
    assert lock.state == "off"
    assert len(lock.shifts) == 1  # one try, then never again
    assert abs(np.median(diffs[-50:]) - 2.0) < 0.5


def test_small_steady_differences_are_not_chased():
    lock = PhaseLock()
    run(lock, lambda start, answer_after: answer_after, 1.0, 1.6)
    assert lock.shifts == []


def test_a_spread_window_decides_nothing():
    lock = PhaseLock()
    rng = np.random.default_rng(1)
    for _ in range(120):
        assert lock.add(float(rng.uniform(0, 20)), 5.0) == 0.0
