"""Reading the recorded rcssserver transcripts (shared/protocol/transcripts/*.jsonl).

Each client's protocol version is worked out from what it sent, with the codec's own init-port
parser and rcssserver's reconnect rule (a reconnect takes the slot's version; a never-used slot
speaks v3), so the tests format every message for the version it was sent to."""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator
from pathlib import Path

import attrs

from fakeserver.protocol import (
    Init,
    InitReply,
    MonitorInit,
    Reconnect,
    ReconnectReply,
    RemoteProtocolError,
    parse_init_port,
    parse_server_message,
    unframe,
)


@attrs.frozen
class Datagram:
    dir: str  # send | recv
    client: str
    raw: bytes
    t: float
    local_port: int
    peer_port: int
    version: int  # the client's protocol version when this datagram went by
    compressed: bool  # a recv datagram that is a zlib stream


def load(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.open(encoding="utf-8")]


def meta(path: Path) -> dict:
    return load(path)[0]


def datagrams(path: Path) -> Iterator[Datagram]:
    versions: dict[str, int] = {}
    pending: dict[str, object] = {}
    slots: dict[tuple[str, int], int] = {}  # (team, unum) -> version
    compressed: set[str] = set()
    for rec in load(path):
        if rec.get("dir") not in ("send", "recv"):
            continue
        client = rec["client"]
        raw = rec["raw"].encode("latin-1")
        if rec["dir"] == "send":
            if rec.get("peer_port") in (6001, 6002) and client not in versions:
                # trainer / online coach: (init [TEAM [NAME]] (version V)); not a player init
                m = re.search(rb"\(version ([0-9.]+)\)", raw)
                versions[client] = int(float(m.group(1))) if m else 5
            elif rec.get("peer_port") == 6000 and client not in versions:
                with contextlib.suppress(RemoteProtocolError):
                    pending[client] = parse_init_port(raw)
        else:
            is_z = not raw.endswith(b"\0")
            if is_z:
                compressed.add(client)
            req = pending.get(client)
            if isinstance(req, MonitorInit):
                versions[client] = 999
            elif isinstance(req, (Init, Reconnect)) and client not in versions:
                event = parse_server_message(unframe(raw), 19)
                if isinstance(req, Init) and isinstance(event, InitReply):
                    versions[client] = int(req.version)
                    slots[(req.team, event.unum)] = int(req.version)
                elif isinstance(req, Reconnect) and isinstance(event, ReconnectReply):
                    versions[client] = slots.get((req.team, req.unum), 3)
        yield Datagram(
            rec["dir"],
            client,
            raw,
            rec["t"],
            rec.get("local_port", 0),
            rec.get("peer_port", 0),
            versions.get(client, 0),
            rec["dir"] == "recv" and not raw.endswith(b"\0"),
        )
