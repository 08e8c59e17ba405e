"""The package data files are what their scripts make from the recorded ground truth."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from paths import SHARED, TRANSCRIPTS

ROOT = Path(__file__).resolve().parents[1]


def _script(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_params_json_is_what_make_params_makes():
    make = _script(ROOT / "fakeserver" / "protocol" / "data" / "make_params.py")
    doc = make.tables(SHARED)
    assert make.check(doc, SHARED) == []
    assert (ROOT / "fakeserver" / "protocol" / "data" / "params.json").read_text() == make.render(doc)


def test_make_params_check_sees_a_wrong_registration():
    make = _script(ROOT / "fakeserver" / "protocol" / "data" / "make_params.py")
    doc = make.tables(SHARED)
    row = next(r for r in doc["server_params"] if r[0] == "back_dash_rate")  # v13
    row[3] = 9  # as if registered for v9: the v9 recording does not send it
    problems = make.check(doc, SHARED)
    assert any("s1_init_v9.jsonl" in p and "back_dash_rate" in p for p in problems)


def test_player_types_json_is_what_make_player_types_makes():
    make = _script(ROOT / "fakeserver" / "core" / "data" / "make_player_types.py")
    made = make.render(TRANSCRIPTS / "s1_init_v19.jsonl")
    assert (ROOT / "fakeserver" / "core" / "data" / "player_types.json").read_text() == made
    assert len(json.loads(made)["player_types"]) == 17
