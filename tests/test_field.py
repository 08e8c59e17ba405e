"""The field model renders what rcssserver shows a player at its initial place before
kick-off, as the s1 transcripts recorded it (left and right, v3 to v19)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fakeserver.bridge.render import see_event
from fakeserver.bridge.view import see_from
from fakeserver.protocol import format_see, parse_see, unframe
from sequences.cases.field import LANDMARKS, initial_position

from paths import TRANSCRIPTS

S1 = sorted(TRANSCRIPTS.glob("s1_init_v*.jsonl"))


def _sees(path):
    rows = [json.loads(line) for line in path.open()]
    return [
        parse_see(unframe(r["raw"].encode("latin-1")))
        for r in rows
        if r.get("dir") == "recv" and r["raw"].startswith("(see")
    ]


def _deterministic(text_objects):
    """Objects with chg presence only where rcssserver decides it without chance: below 20 m
    always, from 40 m never."""
    out = []
    for o in text_objects:
        d = o.dist
        out.append((o.name, d, o.dir, None if d is None or 20 < d < 40 else o.dist_chg is not None))
    return out


@pytest.mark.parametrize("path", S1, ids=lambda p: p.stem)
def test_idle_scene_matches_the_recording(path):
    version = int(path.stem.split("_v")[1].split("_")[0])
    goalie = "goalie" in path.stem
    sees = _sees(path)
    assert sees
    mine = see_event(
        0, see_from(*initial_position("l", 1), version=version, synch_see=version >= 18), version
    )
    for see in sees:
        assert _deterministic(see.objects) == _deterministic(mine.objects), f"goalie={goalie}"
    # and some random draw of the 20-40 m objects gives one of the recorded messages exactly
    texts = {format_see(s, version) for s in sees}
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(200):
        objs = see_from(
            *initial_position("l", 1), version=version, synch_see=version >= 18, rng=rng
        )
        hits += format_see(see_event(0, objs, version), version) in texts
    assert hits > 0


def test_fifty_five_landmarks_in_rcssserver_order():
    assert len(LANDMARKS) == 55
    assert [lm.marker for lm in LANDMARKS[:9]] == [
        ("c",),
        ("c", "t"),
        ("c", "b"),
        ("r", "t"),
        ("r", "b"),
        ("l", "t"),
        ("l", "b"),
        ("g", "r", "b"),
        ("r",),
    ]
    assert sum(lm.kind == "goal" for lm in LANDMARKS) == 2


def test_close_objects_and_lines():
    # standing on the centre spot facing the right goal: (f c) is within 3 m behind nobody,
    # it is under the player: seen by name if in the cone
    objs = see_from(0.5, 0.0, 180.0, version=19, synch_see=True)
    names = [o.name for o in objs]
    assert "flag c" in names
    lines = [o for o in objs if o.kind == "line"]
    assert [o.name for o in lines] == ["line l"]  # inside the field: exactly one line
    # facing a line square on, rcssserver says 90 (s3: ((l r) 53 90))
    assert lines[0].dist == pytest.approx(53.0, abs=0.1) and lines[0].dir == 90.0
    behind = see_from(1.0, 0.0, 0.0, version=19, synch_see=True)  # (f c) 1 m behind
    assert any(o.close and o.kind == "flag" for o in behind)


def test_codec_distance_quantisation_matches_the_recording():
    """fakeserver.protocol.numbers.observed_distance (the codec's, section 7) gives the
    distances rcssserver sent for the landmarks of the s1 idle scene."""
    import math

    from fakeserver.protocol import observed_distance

    see = _sees(TRANSCRIPTS / "s1_init_v19.jsonl")[0]
    x, y = initial_position("l", 1)
    where = {lm.marker: (lm.x, lm.y) for lm in LANDMARKS}
    checked = 0
    for o in see.objects:
        gx, gy = where[o.name.marker]
        actual = math.hypot(gx - x, gy - y)
        assert observed_distance(actual, 0.01) == pytest.approx(o.dist, abs=1e-9), o.name.short
        assert observed_distance(actual, 0.01, focus=actual) == pytest.approx(o.dist, abs=1e-9)
        checked += 1
    assert checked >= 20
