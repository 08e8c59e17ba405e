"""Every client datagram of s2a, s2b, s2c and s2e is classified as recorded and draws the
recorded reply, replayed into the sans-IO server core (codec + roster + session) with no
sockets: the same code the daemon runs.

The summaries list each step's datagram, where it went (the init port or the client's own
port) and the non-periodic replies the real server sent, with the port they came from."""

from __future__ import annotations

import json

import pytest

from fakeserver.core.options import parse_rcss_options
from fakeserver.core.servercore import Closed, Opened, Send, ServerCore
from fakeserver.protocol import (
    Init,
    MonitorInit,
    Reconnect,
    RemoteProtocolError,
    parse_init_port,
    parse_player_datagram,
)

from paths import TRANSCRIPTS
from transcripts import meta

# what the summaries leave out of a step's replies: the init parameters, the monitor stream,
# and the periodic messages once compressed
_SKIP = ("(server_param", "(player_param", "(player_type", "(show ")


def _recorded(step) -> list[tuple[bool, bytes]]:
    """(from_init_port, datagram) of each reply of a step."""
    out = []
    for _t, port, raw in step["replies"]:
        data = raw.encode("latin-1")
        if raw.startswith(_SKIP) or not data.endswith(b"\0"):
            continue
        out.append((port in (6000, 6001, 6002), data))
    return out


def _replay(name: str):
    summary = json.loads((TRANSCRIPTS / f"{name}_summary.json").read_text())
    transcript = next(TRANSCRIPTS.glob(f"{name}_*.jsonl"))
    core = ServerCore(options=parse_rcss_options(meta(transcript)["server_cmd"][1:]))
    addr_of: dict[str, tuple[str, int]] = {}
    port_of: dict[str, int] = {}  # client name -> id of the dedicated port it last got
    results = []
    for step in summary:
        name_ = step["client"]
        if name_ == "-":
            continue
        addr = addr_of.setdefault(name_, ("127.0.0.1", 40000 + len(addr_of)))
        data = step["sent"].encode("latin-1") + (b"\0" if step["nul"] else b"")
        dest = str(step["dest_port"])
        if dest not in ("6000", "dedicated/last"):  # a stranger writes to a client's port
            victim = next(n for n in port_of if n != name_)
            out = core.receive_dedicated(port_of[victim], addr, data).outputs
        elif dest == "6000" or name_ not in port_of:
            out = core.receive_init_port(addr, data).outputs
        else:
            out = core.receive_dedicated(port_of[name_], addr, data).outputs
        produced = []
        for o in out:
            if isinstance(o, Opened):
                port_of[name_] = o.client
            elif isinstance(o, Send):
                produced.append((o.client is None, o.data))
            elif isinstance(o, Closed):
                pass
        # the v8+ own hear goes out right after the next sense_body: within the step
        for c in core.clients.values():
            while c.showing.after_sense_body:
                produced.append((False, c.conn.send(c.showing.after_sense_body.pop(0))))
        # the summaries hold no sense_body (they count each as periodic, the one a
        # (sense_body) asks for too: test_core.py checks that one)
        produced = [
            (init_port, d)
            for init_port, d in produced
            if not d.decode("latin-1").startswith((*_SKIP, "(sense_body"))
        ]
        results.append((step, produced, _recorded(step)))
        for c in core.live:  # the recorded steps are 250 ms or more apart: a new cycle
            c.session.new_cycle()
    return results


@pytest.mark.parametrize("name", ["s2a", "s2b", "s2c", "s2e"])
def test_replies_are_the_recorded_ones(name):
    checked = 0
    for step, produced, recorded in _replay(name):
        if step["sent"].startswith("(dispinit"):
            continue  # monitors are not served (the real server streams (show ...) to them)
        assert produced == recorded, f"{step['label']}: sent {step['sent'][:40]!r}"
        checked += 1
    assert checked >= {"s2a": 45, "s2b": 4, "s2c": 80, "s2e": 15}[name]


def test_classification_of_init_port_datagrams():
    summary = json.loads((TRANSCRIPTS / "s2a_summary.json").read_text())
    kinds = {}
    for step in summary:
        if step["dest_port"] != "dedicated/last" or step["client"].startswith("f"):
            continue
        data = step["sent"].encode("latin-1")
        try:
            kinds[step["sent"][:30]] = type(parse_init_port(data)).__name__
        except RemoteProtocolError as exc:
            kinds[step["sent"][:30]] = exc.replies[0].reason
    assert kinds["(init TeamA (version 19))"] == "Init"
    assert kinds["(init TeamA (version 2.5))"] == "Init"
    assert kinds["(reconnect TeamA 2)"] == "Reconnect"
    assert kinds["(dispinit version 5)"] == "MonitorInit"
    assert kinds["(init Team!A (version 19))"] == "illegal_teamname_or_too_long_teamname"
    assert kinds["(init (version 19))"] == "illegal_teamname"
    assert kinds["(foo)"] == "unknown_command"
    assert kinds["(init TeamA (version x))"] == "illegal_command_form"
    assert parse_init_port(b"(init TeamA (version 2.5))") == Init("TeamA", 2.5)
    assert parse_init_port(b"(reconnect TeamA)") == Reconnect("TeamA)", None)
    assert parse_init_port(b"(dispinit version 5)") == MonitorInit(5.0)


def test_big_datagrams_answer_as_rcssserver_before_it_crashes():
    """s2d: 8193 and 9000 bytes crash rcssserver 19 after its replies; we reply the same and
    go on."""
    for path in sorted(TRANSCRIPTS.glob("s2d_big_datagram_*.jsonl")):
        rows = [json.loads(line) for line in path.open()]
        sent = [r for r in rows if r.get("dir") == "send" and r["len"] > 1000]
        if not sent:
            continue
        big = sent[0]
        i = rows.index(big)
        recorded = []
        for r in rows[i + 1 :]:
            if r.get("dir") == "send":
                break
            if r.get("dir") == "recv" and not r["raw"].startswith(("(sense_body", "(see")):
                recorded.append(r["raw"].encode("latin-1"))
        dg = parse_player_datagram(big["raw"].encode("latin-1"))
        replies = [*dg.replies_before(19), *dg.replies_after()]
        from fakeserver.protocol import ServerConnection

        conn = ServerConnection(19)
        assert [conn.send(r) for r in replies] == recorded, path.name
