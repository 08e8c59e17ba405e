"""Where a bench writes its figures: ``bench/results/NAME`` (kept out of git), announced."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_results(name: str, data, indent: int = 1) -> Path:
    """``data`` as JSON into ``bench/results/NAME``; prints where it went."""
    path = RESULTS / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=indent) + "\n", encoding="utf-8")
    print(f"wrote {path}")
    return path
