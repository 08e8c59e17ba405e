"""The real-time clock: a cycle every ``simulator_step`` (divided by ``--time-scale``), cycle
boundaries the sums of the cycles' lengths from one monotonic start; what is due later in a
cycle (classic sees at rcssserver's visual checks, or where the recording had them) sent at
its offset. Each client's socket is read by a task of its own, as datagrams arrive.

For a lone expert under recorded timing the clock also keeps the phase: the first cycle
starts where the recording's did after the init reply, and the cycle's boundaries follow
the expert's own timer (:class:`~fakeserver.core.phase.PhaseLock`)."""

from __future__ import annotations

import trio

from ..core.phase import PhaseLock
from .clock import ClockHost, sleep_until_precisely
from .config import Runtime

__all__ = ["RealtimeClock"]


class RealtimeClock:
    """The clock loop and socket reading of a real-time daemon (``server``: its
    :class:`~fakeserver.daemon.daemon.FakeServer`)."""

    def __init__(self, server: ClockHost) -> None:
        self.server = server
        config = server.config
        #: the lock of the cycle phase to a lone expert's own timer, where the recording says
        #: when it answered
        self.phase = PhaseLock() if config.phase_lock else None
        #: a new time for the next cycle boundary (:meth:`rephase`), and the scope of the
        #: sleep until the boundary, to wake it
        self._next_boundary: float | None = None
        self._boundary_sleep: trio.CancelScope | None = None
        self._cycle_start: float | None = None  # the start of the cycle being shown
        self._phase_shift_s = 0.0  # owed to the next boundary

    @property
    def stamps_arrivals(self) -> bool:
        """Sockets stamp each datagram's arrival: the phase lock times answers by their
        arrival, not by when the loop got to them (a real clock only: a virtual one has no
        kernel stamps to agree with)."""
        return self.phase is not None and self.server.config.spin > 0

    async def run(self) -> None:
        server, config = self.server, self.server.config
        step, scale = config.step_s, config.time_scale
        # each boundary is the one before plus the cycle's length: ``simulator_step``, or as
        # long as the recorded cycle shown (rcssserver's real cycles run about 1% long, and
        # an agent's own timer drifts against them); sums of exact floats, no drift
        boundary = trio.current_time()
        k = 0
        while True:
            boundary = await self._sleep_to_boundary(boundary)
            if server.held:
                await server.until_released()
                boundary = trio.current_time()  # no burst of missed cycles
            late = trio.current_time() - boundary
            self._cycle_start = boundary
            cycle = server.begin_cycle(k, timed=True)
            # how late the cycle started, and how long presenting it took (ms), for status
            server.timing.add(late * 1000.0, (trio.current_time() - boundary) * 1000.0)
            server.flush_log()
            for offset, cid, kind, index in cycle.later:
                await sleep_until_precisely(boundary + offset / 1000.0 / scale, config.spin)
                message = server.core.later_message(cid, kind, index, trio.current_time())
                if message is not None:
                    server.send(message)
            length = step if cycle.length_ms is None else cycle.length_ms / 1000.0 / scale
            boundary += length + self._phase_shift_s
            self._phase_shift_s = 0.0
            k += 1

    async def _sleep_to_boundary(self, boundary: float) -> float:
        """Sleep until the boundary, or until the one :meth:`rephase` set; returns it."""
        while True:
            if self._next_boundary is not None:
                boundary, self._next_boundary = self._next_boundary, None
            with trio.CancelScope() as scope:
                self._boundary_sleep = scope
                await sleep_until_precisely(boundary, self.server.config.spin)
            self._boundary_sleep = None
            if not scope.cancelled_caught:
                return boundary

    def send(self, rt: Runtime, data: bytes) -> None:
        self.server.send_now(rt, data)

    async def read_client(self, rt: Runtime) -> None:
        """The client's task: its datagrams handled as they arrive, until it is closed."""
        timed = self._phase_answer if self.phase is not None else None
        await self.server.receive_as_they_arrive(rt, timed)

    def opened(self, cid: int) -> None:
        """A player connected: the next boundary is its first cycle."""

    def client_gone(self, cid: int) -> None:
        """A client is closed: nothing waits for it in real time."""

    def client_done(self, cid: int | None = None) -> None:
        """A client sent (done) or went away: nothing waits for it in real time."""

    def rephase(self, cid: int) -> None:
        """A lone expert whose first sequence has recorded timing: its first cycle starts
        where the recording's did after the init reply (now), as an exact replay times it, so
        that the recorded cycles have the same phase against the agent's own timer."""
        server = self.server
        if len(server.core.view().live) != 1:
            return
        config = server.config
        phase = server.core.first_phase_ms(cid, config.options.server["simulator_step"])
        if phase is None:
            return
        self._next_boundary = trio.current_time() + phase / 1000.0 / config.time_scale
        server.runtimes[cid].log.info("phase", first_cycle_ms=phase)
        if self._boundary_sleep is not None:
            self._boundary_sleep.cancel()

    def _phase_answer(self, rt: Runtime, arrived: float) -> None:
        """The cycle's first body command from a lone expert under recorded timing: when it
        arrived against when it came in the recording."""
        core, scale = self.server.core, self.server.config.time_scale
        if self._cycle_start is None or len(core.view().live) != 1:
            return
        problem = core.presented_problem(rt.client_id, facts=True)
        if problem is None or problem.answer_offset_ms is None:
            return
        live_ms = (arrived - self._cycle_start) * 1000.0 * scale
        lock = self.phase
        before = lock.state
        shift = lock.add(live_ms, problem.answer_offset_ms)
        if shift:
            self._phase_shift_s += shift / 1000.0 / scale
            rt.log.info("phase shift", cycle=core.view().cycle, shift_ms=round(shift, 2), lock=lock.state.value)
        elif lock.state != before:
            rt.log.info("phase lock", cycle=core.view().cycle, lock=lock.state.value)

    def close(self) -> None:
        pass
