"""The cycle phase lock (fakeserver.core.phase) with simulated agents: one that acts on its
own 20 ms timer (its answer's offset after the sense_body depends on where the cycle starts),
one that answers on arrival (it does not)."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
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


def test_an_agent_that_answers_on_arrival_is_left_alone_whatever_its_jitter():
    # a probe whose answer looks like a quarter to a half of it followed is asked again,
    # larger: an agent on arrival must still come out off, not locked by a run of chance
    states = set()
    for seed in range(200):
        lock = PhaseLock()
        run(lock, lambda start, phase: 3.0, 5.0, 5.0, cycles=300, seed=seed)
        states.add(lock.state.value)
    assert states == {"off"}


def test_an_agent_that_answers_on_arrival_is_left_alone():
    lock = PhaseLock()
    # it answers 3 ms after each sense_body, wherever the cycle starts; it did in 1 ms when recorded
    diffs = run(lock, lambda start, answer_after: answer_after, 1.0, 3.0)
    assert lock.state == "off"
    assert len(lock.shifts) == 1  # one try, then never again
    assert abs(np.median(diffs[-50:]) - 2.0) < 0.5


def test_small_steady_differences_are_probed_once_then_left():
    """Too small a difference to tell: one probe of the first shift's size; an agent that
    answers on arrival does not follow it, and is left alone."""
    lock = PhaseLock()
    run(lock, lambda start, answer_after: answer_after, 1.0, 1.6)
    assert lock.shifts == [lock.min_shift_ms] and lock.state == "off"


def test_a_spread_window_decides_nothing():
    lock = PhaseLock()
    rng = np.random.default_rng(1)
    for _ in range(120):
        assert lock.add(float(rng.uniform(0, 20)), 5.0) == 0.0


def test_an_answer_is_timed_by_its_arrival_not_by_when_it_was_read():
    """The daemon's loop may be busy when the agent's answer comes; the lock must see when it
    came (a kernel stamp), or it locks the phase that many milliseconds off."""
    import socket
    import sys
    import time

    import pytest

    from fakeserver.daemon.udp import UdpSocket

    if not sys.platform.startswith("linux"):
        pytest.skip("kernel arrival stamps are Linux's")
    daemon_side = UdpSocket("127.0.0.1", 0)
    agent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        agent.bind(("127.0.0.1", 0))
        daemon_side.connect(agent.getsockname())
        agent.connect(daemon_side.getsockname())
        assert daemon_side.stamp_arrivals()
        # Linux turns arrival stamping on lazily: a datagram that comes before it is on is
        # stamped when it is read. Once one has come through, it is on.
        agent.send(b"(warm)\0")
        deadline = time.monotonic() + 2.0
        while not daemon_side.recv_ready_stamped() and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(0.01)
        agent.send(b"(turn 10)\0")
        time.sleep(0.05)  # the loop is elsewhere
        agent.send(b"(dash 80)\0")
        deadline = time.monotonic() + 2.0
        got = []
        while len(got) < 2 and time.monotonic() < deadline:
            got += daemon_side.recv_ready_stamped()
        assert [d for d, _age in got] == [b"(turn 10)\0", b"(dash 80)\0"]
        first, second = (age for _d, age in got)
        assert 0.045 <= first < 2.0
        assert 0.0 <= second < first - 0.04
    finally:
        agent.close()
        daemon_side.close()


@given(recorded=st.floats(0, 20), live=st.floats(0, 20), seed=st.integers(0, 1000))
@example(recorded=0.0, live=0.0, seed=208)  # the jitter made the 1 ms probe look half followed
@settings(max_examples=40, deadline=None)
def test_once_locked_the_phase_is_held_to_a_fraction_of_a_millisecond(recorded, live, seed):
    """With 0.3 ms of jitter on each answer, tracking the median of the last differences
    keeps the timer within 0.15 ms of its recorded phase (the first shift alone leaves up to
    the fine step)."""
    lock = PhaseLock()
    diffs = run(lock, timer_agent_offset, recorded, live, cycles=600, seed=seed)
    tail = diffs[-200:]
    near = np.where(np.abs(tail) > 10.0, np.abs(np.abs(tail) - 20.0), tail)  # the wrap: a period off
    assert lock.state == "locked"
    assert abs(float(np.median(near))) < 0.15
