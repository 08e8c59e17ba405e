"""Timing: the see schedule against rcssserver's recorded periods (s3c_timing.txt), and the
daemon's cycle scheduler in virtual time (autojump_clock), plus one short real-time check."""

from __future__ import annotations

import statistics

import pytest
import trio

from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.protocol import Think
from fakeserver.protocol.timing import ViewClock, visual_checks_in_cycle

from helpers import ScriptedAgent, numbered_sequence


def _see_times(width, quality, synch, cycles=120):
    clock = ViewClock()
    out = []
    for k in range(cycles):
        out += [k * 100 + t for t in clock.sees_in_cycle(k, synch, width, quality)]
    return out


def _periods(times):
    return [b - a for a, b in zip(times, times[1:], strict=False)]


# recorded means (ms) from s3c_timing.txt; the real server runs ~1% slow, so compare to 100 ms cycles
@pytest.mark.parametrize(
    "width,quality,synch,mean,pattern",
    [
        ("narrow", "high", False, 75, {70, 80}),  # recorded 71/81 alternating
        ("narrow", "low", False, 37.5, {30, 40}),  # recorded 30/40/41
        ("normal", "high", False, 150, {150}),
        ("normal", "low", False, 75, {70, 80}),
        ("wide", "high", False, 300, {300}),
        ("wide", "low", False, 150, {150}),
        ("narrow", "high", True, 100, {100}),
        ("normal", "high", True, 200, {200}),
        ("wide", "high", True, 300, {300}),
    ],
)
def test_see_periods_match_rcssserver(width, quality, synch, mean, pattern):
    periods = _periods(_see_times(width, quality, synch))
    assert statistics.mean(periods) == pytest.approx(mean, rel=0.02)
    assert set(periods) == pattern


def test_visual_checks_fall_on_10ms_ticks():
    assert visual_checks_in_cycle(0) == [0.0, 40.0, 80.0]
    assert visual_checks_in_cycle(1) == [20.0, 50.0, 90.0]
    assert visual_checks_in_cycle(2) == [30.0, 70.0]
    assert sum(len(visual_checks_in_cycle(k)) for k in range(3)) == 8  # 300 ms / 37.5 ms


def _server_with_cycle_starts(tmp_path):
    """A daemon (no spin, for the virtual clock) and the list its cycle starts go into."""
    server = FakeServer(ServeConfig(port=0, spin=0, case_log=str(tmp_path / "c.jsonl")))
    starts = []
    original = server.begin_cycle

    def spy(k, **kw):
        starts.append(trio.current_time())
        return original(k, **kw)

    server.begin_cycle = spy
    return server, starts


async def test_cycle_boundaries_do_not_drift(autojump_clock, tmp_path):
    server, starts = _server_with_cycle_starts(tmp_path)
    async with trio.open_nursery() as nursery:
        await nursery.start(server.serve)
        await trio.sleep(100.05)  # 1000 cycles of virtual time
        nursery.cancel_scope.cancel()
    assert len(starts) == 1001
    t0 = starts[0]
    assert max(abs(t - (t0 + k * 0.1)) for k, t in enumerate(starts)) < 1e-9


async def test_time_scale_shortens_the_cycle(autojump_clock, tmp_path):
    server = FakeServer(
        ServeConfig(port=0, spin=0, time_scale=4.0, case_log=str(tmp_path / "c.jsonl"))
    )
    async with trio.open_nursery() as nursery:
        await nursery.start(server.serve)
        await trio.sleep(10.0)
        nursery.cancel_scope.cancel()
    assert server.core.view().cycle in (399, 400)


async def test_synch_mode_waits_1250ms_for_a_silent_client(autojump_clock, tmp_path):
    server = FakeServer(
        ServeConfig(port=0, spin=0, clock="synch", case_log=str(tmp_path / "c.jsonl"))
    )
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        agent = ScriptedAgent(port)
        await agent.connect()
        thinks = []

        async def listen():
            while True:
                data, _ = await agent.sock.recvfrom(65536)
                if isinstance(agent.conn.receive_datagram(data), Think):
                    thinks.append(trio.current_time())

        nursery.start_soon(listen)
        await trio.sleep(13.0)
        nursery.cancel_scope.cancel()
    agent.close()
    gaps = _periods(thinks)
    assert len(thinks) >= 8
    # before kick-off each cycle also sleeps 50 ms, as rcssserver does
    assert all(g == pytest.approx(1.30, abs=0.02) for g in gaps[1:]), gaps


async def test_realtime_cycle_period_is_100ms(tmp_path):
    """One short check on the wall clock: sense_body every 100 ms."""
    from fakeserver.protocol import SenseBody

    server = FakeServer(ServeConfig(port=0, case_log=str(tmp_path / "c.jsonl")))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        agent = ScriptedAgent(port)
        await agent.connect()
        stamps = []
        with trio.move_on_after(1.6):
            while True:
                data, _ = await agent.sock.recvfrom(65536)
                if isinstance(agent.conn.receive_datagram(data), SenseBody):
                    stamps.append(trio.current_time())
        nursery.cancel_scope.cancel()
    agent.close()
    periods = _periods(stamps)
    assert len(periods) >= 12
    # boundaries come from one monotonic start: a late cycle is not carried into the next,
    # so the mean over the window holds even where single cycles are late on a loaded machine
    assert (stamps[-1] - stamps[0]) / len(periods) == pytest.approx(0.100, abs=0.005)
    assert statistics.median(periods) == pytest.approx(0.100, abs=0.010)


async def test_a_lone_expert_gets_the_recorded_phase_and_cycle_lengths(autojump_clock, tmp_path):
    """Recorded timing: the first cycle comes where the recording's did after the init reply,
    and each cycle lasts as long as its recorded one (then the nominal 100 ms, idle); the
    sequence opens mid-game, so the lead-in's whole cycles before kick-off come first, at
    the nominal 100 ms (the phase against the agent's timer is kept)."""
    import attrs

    from fakeserver.daemon.control import handle_request
    from sequences.cases.seqfile import sequence_to_lines

    server, starts = _server_with_cycle_starts(tmp_path)
    seq = numbered_sequence(3, "phase", timing="recorded")
    problems = [
        attrs.evolve(p, cycle_ms=101.0 + i, since_init_ms=70.8 + 101.0 * i)
        for i, p in enumerate(seq.problems)
    ]
    seq = attrs.evolve(seq, problems=tuple(problems))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq))})
        await trio.sleep(0.033)  # somewhere inside a cycle
        agent = ScriptedAgent(port)
        await agent.connect()
        connected = trio.current_time()
        await trio.sleep(1.5)
        nursery.cancel_scope.cancel()
    after = [t - connected for t in starts if t > connected]
    assert after[0] == pytest.approx(0.0708, abs=0.002)
    gaps = [round((b - a) * 1000.0, 3) for a, b in zip(after, after[1:], strict=False)]
    lead_in = server.config.lead_in
    assert lead_in > 0 and gaps[: lead_in + 4] == [100.0] * lead_in + [101.0, 102.0, 103.0, 100.0]
    agent.close()
