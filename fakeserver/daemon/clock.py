"""Waiting for a cycle boundary on time."""

from __future__ import annotations

import trio

__all__ = ["sleep_until_precisely", "HARD_SPIN"]

#: seconds before a realtime boundary from which the clock waits without yielding
HARD_SPIN = 0.0002


async def sleep_until_precisely(deadline: float, spin: float) -> None:
    """``trio.sleep_until`` that is not a millisecond late: sleep to ``spin`` seconds before
    the deadline, then yield to the other tasks until it is reached. (``spin=0`` for virtual
    clocks, where time only moves while every task sleeps.)"""
    if spin <= 0:
        await trio.sleep_until(deadline)
        return
    if deadline - trio.current_time() > spin:
        await trio.sleep_until(deadline - spin)
    # yield to the other tasks until just before the boundary, then wait it out without
    # yielding: a task run at the boundary (a datagram to handle, a control request) would
    # make the cycle that much late
    while trio.current_time() < deadline - HARD_SPIN:
        await trio.lowlevel.checkpoint()
    while trio.current_time() < deadline:
        pass
