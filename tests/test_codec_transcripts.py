"""The codec against the ground truth: every server datagram rcssserver 19 sent in the
recorded transcripts parses into events, and those events format back to the same bytes."""

from __future__ import annotations

import pytest

from fakeserver.protocol import (
    RawMessage,
    See,
    SenseBody,
    format_server_message,
    frame,
    parse_server_message,
    unframe,
)

from paths import TRANSCRIPT_FILES
from transcripts import datagrams


def _roundtrip(path):
    count = 0
    kinds = {}
    compression = {}
    for d in datagrams(path):
        if d.dir != "recv":
            continue
        text = unframe(d.raw, d.compressed)
        event = parse_server_message(text, max(d.version, 1))
        level = 0
        if d.compressed:
            # rcssserver uses the level the client asked for; s2c asks for 1
            level = compression.setdefault(d.client, d.raw[1] == 0x01 and 1 or 6)
        again = frame(format_server_message(event, max(d.version, 1)), level)
        assert again == d.raw, f"{path.name}: {d.client} v{d.version}: {text[:120]!r}"
        kinds[type(event).__name__] = kinds.get(type(event).__name__, 0) + 1
        count += 1
    return count, kinds


@pytest.mark.parametrize("path", TRANSCRIPT_FILES, ids=lambda p: p.stem)
def test_every_server_datagram_round_trips(path):
    count, kinds = _roundtrip(path)
    assert count > 0


def test_round_trip_covers_the_whole_recording():
    total = 0
    kinds: dict[str, int] = {}
    for path in TRANSCRIPT_FILES:
        n, k = _roundtrip(path)
        total += n
        for name, c in k.items():
            kinds[name] = kinds.get(name, 0) + c
    # about 18,000 datagrams, nearly all of them see and sense_body, none left unparsed
    assert total >= 18_000
    assert kinds["SenseBody"] > 7_000 and kinds["See"] > 4_000
    assert kinds.get("RawMessage", 0) < 100  # only trainer, coach and monitor messages


def test_see_objects_are_typed():
    """A parsed see carries typed objects, not strings."""
    see = parse_server_message(
        '(see 0 ((f c t) 4.3 45 0 0) ((f r t) 55.7 3) ((b) 0.7 0 0 0) ((p "TeamA" 2) 9 -28 0 0 -28 -28 k) '
        "((l r) 53 90) ((F) 2.1 170) ((p) 40.4 12))",
        19,
    )
    assert isinstance(see, See)
    flag, far_flag, ball, player, line, close, unknown = see.objects
    assert (flag.kind, flag.marker, flag.dist, flag.dir, flag.dist_chg) == (
        "flag",
        ("c", "t"),
        4.3,
        45,
        0.0,
    )
    assert far_flag.dist_chg is None
    assert ball.kind == "ball" and ball.dist == 0.7
    assert (player.team, player.unum, player.body, player.head, player.action) == (
        "TeamA",
        2,
        -28,
        -28,
        "k",
    )
    assert line.kind == "line" and line.marker == ("r",)
    assert close.close and close.kind == "flag"
    assert unknown.team is None and unknown.unum is None


def test_long_names_and_negative_zero():
    text = "(see 0 ((flag c) 9.3 -50 -0 -0) ((player TeamA 1) 6 30 0 0) ((goal r) 66.7 34))"
    see = parse_server_message(text, 3)
    assert see.objects[0].dist_chg == 0.0 and str(see.objects[0].dist_chg) == "-0.0"
    assert format_server_message(see, 3) == text
    # the same scene for a v6+ client has short names
    assert format_server_message(see, 19).startswith('(see 0 ((f c) 9.3 -50 -0 -0) ((p "TeamA" 1)')


def test_low_quality_see_has_directions_only():
    text = '(see 12 ((f r t) -46) ((p "TeamB" 2) -45) ((l r) 90))'
    see = parse_server_message(text, 8)
    assert all(o.dist is None for o in see.objects)
    assert format_server_message(see, 8) == text


def test_raw_messages_are_only_for_trainers_and_monitors():
    for path in TRANSCRIPT_FILES:
        for d in datagrams(path):
            if d.dir == "recv":
                event = parse_server_message(unframe(d.raw, d.compressed), max(d.version, 1))
                if isinstance(event, RawMessage):
                    head = event.text.split(" ", 1)[0]
                    assert head in ("(show", "(see_global", "(ok", "(init"), event.text[:60]


def test_sense_body_layouts_by_version():
    sb = SenseBody(0)
    expected = {
        3: "(sense_body 0 (view_mode high normal) (stamina 8000 1) (speed 0) (kick 0) (dash 0) (turn 0) (say 0))",
        5: "(sense_body 0 (view_mode high normal) (stamina 8000 1) (speed 0) (head_angle 0) (kick 0) (dash 0) (turn 0) (say 0) (turn_neck 0))",
        7: "(sense_body 0 (view_mode high normal) (stamina 8000 1) (speed 0 0) (head_angle 0) (kick 0) (dash 0) (turn 0) (say 0) (turn_neck 0) (catch 0) (move 0) (change_view 0))",
    }
    for version, text in expected.items():
        assert format_server_message(sb, version) == text
    v19 = format_server_message(sb, 19)
    assert "(stamina 8000 1 130600)" in v19 and "(change_focus 0)" in v19
    assert v19.endswith("(foul (charged 0) (card none)) (focus_point 0 0))")
    assert "(collision none)" in format_server_message(sb, 12)
    assert "(foul" not in format_server_message(sb, 13)
