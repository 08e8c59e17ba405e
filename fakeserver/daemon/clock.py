"""The clock's interface, both ways: what the daemon asks of a clock (:class:`Clock`, which
:class:`~.synch.SynchClock` and :class:`~.realtime.RealtimeClock` are) and what a clock may
use of the daemon (:class:`ClockHost`, which
:class:`~.daemon.FakeServer` is); and waiting for a cycle boundary on time."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import trio

if TYPE_CHECKING:  # names for the annotations only: no import at run time
    from ..core.results import Cycle, Send
    from ..core.servercore import ServerCore
    from .config import Runtime, ServeConfig
    from .status import CycleTiming

__all__ = ["Clock", "ClockHost", "sleep_until_precisely", "HARD_SPIN"]


class Clock(Protocol):
    """A daemon's clock loop and its way of reading the clients' sockets: the one place the
    mode (real time or synch) is told. The daemon calls only these."""

    #: whether the clients' sockets stamp each datagram's arrival (the phase lock needs it)
    stamps_arrivals: bool

    async def run(self) -> None:
        """Run cycles until cancelled."""

    async def read_client(self, rt: Runtime) -> None:
        """Read one client's socket for as long as it is open."""

    def send(self, rt: Runtime, data: bytes) -> None:
        """Send ``data`` to the client now, or with the cycle's other datagrams."""

    def opened(self, cid: int) -> None:
        """A client's port was opened."""

    def rephase(self, cid: int) -> None:
        """A client got its init reply: its first cycle may start in a phase of its own."""

    def client_done(self, cid: int | None = None) -> None:
        """A client sent ``(done)`` (or went away)."""

    def client_gone(self, cid: int) -> None:
        """A client is closed."""

    def close(self) -> None:
        """The daemon stops."""


class ClockHost(Protocol):
    """What a clock may use of its daemon: the core through its calls (read through
    :meth:`~fakeserver.core.servercore.ServerCore.view`), the settings, the clients'
    runtimes, the cycle calls that apply what the core returns, sending, and the case
    log's hold."""

    core: ServerCore
    config: ServeConfig
    runtimes: dict[int, Runtime]
    timing: CycleTiming

    @property
    def held(self) -> bool:
        """Paused, or held by a case log that does not take its records."""

    async def until_released(self) -> None: ...

    def begin_cycle(self, k: int, timed: bool = False) -> Cycle: ...

    def begin_client_cycle(self, cid: int) -> Cycle: ...

    def send(self, out: Send) -> None: ...

    def send_now(self, rt: Runtime, data: bytes) -> None: ...

    def read_client(self, rt: Runtime) -> None: ...

    def read_one(self, rt: Runtime) -> None: ...

    async def receive_as_they_arrive(self, rt: Runtime, first_answer=None) -> None: ...

    def flush_log(self) -> None: ...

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
