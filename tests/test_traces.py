"""Every line of the shared traces parses through the codec, with the counts the data README
gives for the agents' commands."""

from __future__ import annotations

from collections import Counter

import pytest

from fakeserver.bridge.trace import read_trace
from fakeserver.protocol import Dash, Kick, Move, See, SenseBody, Tackle, Turn

from paths import DATA

TRACES = {
    "krislet_small_1.lsf": {
        "lines": 589
    },  # 588 newlines (the README's count); the last line has none
    "turn_last_seen_ball_carleton_1.lsf.gz": {
        "lines": 15090,
        Dash: 2515,
        Turn: 1061,
        Kick: 46,
        Move: 1,
    },
    "helios_base_l_7.lsf.gz": {Dash: 2245, Turn: 1573, Kick: 16, Tackle: 1, Move: 13},
    "helios_base_l_7.jsonl.gz": {Dash: 2245, Turn: 1573, Kick: 16, Tackle: 1, Move: 13},
}


@pytest.mark.parametrize("name", sorted(TRACES))
def test_every_trace_line_parses(name):
    lines = list(read_trace(DATA / name))
    errors = [(ln.lineno, ln.error, ln.text[:80]) for ln in lines if ln.error]
    assert errors == []
    expected = TRACES[name]
    if "lines" in expected:
        assert len(lines) == expected["lines"]
    counts = Counter(type(e) for ln in lines if ln.direction == "c2s" for e in ln.events)
    for kind, n in expected.items():
        if kind != "lines":
            assert counts[kind] == n, kind.__name__
    server = Counter(type(e) for ln in lines if ln.direction == "s2c" for e in ln.events)
    assert server[See] > 100 and server[SenseBody] > 100


def test_bad_lines_are_reported_with_file_and_line(tmp_path):
    path = tmp_path / "bad.lsf"
    path.write_text(
        "(init Carleton (version 9))\n(sense_body 0 (view_mode high\n(dash 50)\n(foo bar)\n"
    )
    lines = list(read_trace(path))
    assert [ln.lineno for ln in lines if ln.error] == [2, 4]
    assert all(ln.path == str(path) for ln in lines)
    assert lines[2].events == (Dash(50.0),)
