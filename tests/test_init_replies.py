"""The init reply sequences for versions 3..19 come out byte-identical to rcssserver's.

Given what varies per server start (the random seed and the heterogeneous types 1..17, taken
from the recording), everything else comes from the codec's own tables: rcssserver 19's
defaults with the recording's command-line options applied."""

from __future__ import annotations

import pytest

from fakeserver.core.options import parse_rcss_options
from fakeserver.protocol import (
    InitReply,
    Ok,
    PlayerParamMessage,
    PlayerType,
    PlayerTypeMessage,
    ServerConnection,
    ServerParamMessage,
    parse_server_message,
    unframe,
)

from paths import TRANSCRIPTS
from transcripts import datagrams, meta

S1 = sorted(TRANSCRIPTS.glob("s1_init_v*.jsonl"))


def _recorded_replies(path):
    """The datagrams the client got before the first sense_body."""
    out = []
    version = None
    for d in datagrams(path):
        if d.dir != "recv":
            continue
        if d.raw.startswith(b"(sense_body") or d.raw.startswith(b"(see"):
            break
        out.append(d.raw)
        version = d.version
    return version, out


@pytest.mark.parametrize("path", S1, ids=lambda p: p.stem)
def test_init_reply_sequence_is_byte_identical(path):
    version, recorded = _recorded_replies(path)
    server_cmd = meta(path)["server_cmd"][1:]
    options = parse_rcss_options(server_cmd)
    assert options.ignored == ("CSVSaver::save",)
    events = [InitReply("l", 1, "before_kick_off")]
    if version >= 7:
        texts = [unframe(r) for r in recorded]
        pp = next(t for t in texts if t.startswith("(player_param"))
        seed = parse_server_message(pp, version).params["random_seed"] if version >= 8 else -1
        player = options.player.evolve(random_seed=seed)
        recorded_types = [
            parse_server_message(t, version).player_type
            for t in texts
            if t.startswith("(player_type")
        ]
        # type 0 is rcssserver's default type, not a recorded value
        assert (
            recorded_types[0] == PlayerType.default(0)
            or version < 18
            and (recorded_types[0].format(version) == PlayerType.default(0).format(version))
        )
        types = [PlayerType.default(0), *recorded_types[1:]]
        events += [ServerParamMessage(options.server), PlayerParamMessage(player)]
        events += [PlayerTypeMessage(t) for t in types]
    if version >= 18:
        events.append(Ok("synch_see"))
    conn = ServerConnection(version)
    produced = [conn.send(e) for e in events]
    assert len(produced) == len(recorded)
    for mine, theirs in zip(produced, recorded, strict=True):
        assert mine == theirs


def test_versions_below_7_get_only_the_init():
    conn = ServerConnection(5)
    assert conn.send(InitReply("r", 3, "before_kick_off")) == b"(init r 3 before_kick_off)\0"


def test_parameter_counts_per_version():
    """The counts the notes give for each version (PROTOCOL_NOTES section 3)."""
    from fakeserver.protocol import PlayerParams, ServerParams

    sp = ServerParams.defaults()
    pp = PlayerParams.defaults()
    expected_server = {8: 137, 9: 167, 13: 182, 15: 188, 17: 196, 18: 196, 19: 200}
    expected_player = {8: 23, 9: 23, 13: 24, 15: 29, 19: 29}
    for v, n in expected_server.items():
        assert len(sp.sent_names(v)) == n
    for v, n in expected_player.items():
        assert len(pp.sent_names(v)) == n
    assert len(sp.format(7)[len("(server_param ") : -1].split(" ")) == 103
    keys = {v: sp.format(v).count(")(") + 1 for v in (8, 19)}
    assert keys == {8: 137, 19: 200}
    assert PlayerType.default().format(13).count("(") - 1 == 12
    assert PlayerType.default().format(15).count("(") - 1 == 15
    assert PlayerType.default().format(18).count("(") - 1 == 26
    assert PlayerType.default().format(19).count("(") - 1 == 30


def test_overrides_change_the_message():
    from fakeserver.protocol import ServerParams

    sp = ServerParams.defaults().evolve(synch_mode=True, port=6100, goal_width=20.5)
    text = sp.format(19)
    assert "(synch_mode 1)" in text and "(port 6100)" in text and "(goal_width 20.5)" in text
    assert ServerParams.parse(text, 19) == sp
