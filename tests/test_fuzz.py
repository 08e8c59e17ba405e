"""Fuzzing in CI, bounded in count and time: hypothesis over both sides of the codec and the
control protocol, and a loopback fuzz of a running daemon (``bench/fuzz.py`` runs a million)."""

from __future__ import annotations

import contextlib
import json
import random

import pytest
import trio
from hypothesis import given, settings
from hypothesis import strategies as st

from expert_adapters.fuzz import COMMANDS, datagrams
from fakeserver.daemon.control import _reply
from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.protocol import ClientConnection, ProtocolError, ServerConnection

from helpers import fuzz_daemon

hostile = st.one_of(
    st.binary(max_size=300),
    st.integers(0, 2**32).map(lambda seed: next(datagrams(random.Random(seed)))),
    st.sampled_from(COMMANDS).map(lambda c: c + b"\0"),
)


@pytest.mark.parametrize("side", [ServerConnection, ClientConnection])
@settings(max_examples=300, deadline=None)
@given(st.sampled_from([3, 7, 8, 13, 18, 19]), st.lists(hostile, min_size=1, max_size=5))
def test_either_side_of_the_codec_raises_only_protocol_errors(side, version, data):
    conn = side(version)
    for d in data:
        with contextlib.suppress(ProtocolError):
            conn.receive_datagram(d)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner, max_size=4),
    max_leaves=12,
)
requests = st.one_of(
    st.binary(max_size=200),
    st.fixed_dictionaries(
        {"op": st.sampled_from(["feed", "status", "wait", "pause", "resume", "x", None])},
        optional={"path": json_values, "sequence": json_values, "to": json_values,
                  "timeout": json_values, "hold": json_values},  # fmt: skip
    ).map(lambda d: json.dumps(d).encode()),
)


@settings(max_examples=150, deadline=None)
@given(requests)
async def test_every_control_request_gets_a_json_reply(tmp_path_factory, line):
    server = FakeServer(ServeConfig(port=0, case_log=str(tmp_path_factory.mktemp("c") / "c.jsonl")))
    with trio.fail_after(10):
        reply = await _reply(server, line)
    assert isinstance(reply, dict) and "ok" in reply
    json.dumps(reply)


async def test_a_running_daemon_under_fire_keeps_serving(tmp_path, autojump_clock):
    """On the virtual clock: the hostile datagrams and the agent share the event loop, and
    time moves only while all of them wait, so every answer is in its cycle under any load
    (bench/fuzz.py runs the same on the real clock, and times it)."""
    got = await fuzz_daemon(tmp_path / "cases.jsonl", n=6000, seed=1, virtual=True)
    assert got["sent"] == 6000
    assert got["alive"]
    assert got["good_feed"]["state"] == "done" and got["good_feed"]["presented"] == 201
    # the well-behaved agent answered every one of its problems, each in its cycle
    actions = [c["action"]["name"] for c in got["good_cases"]]
    assert actions == ["dash"] * 200
    assert got["bad_lines"] == 0 and got["longest_line"] < 64 * 1024
