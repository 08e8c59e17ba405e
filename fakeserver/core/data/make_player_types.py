"""Writes ``player_types.json`` beside it from a recorded rcssserver 19 start.

    python fakeserver/core/data/make_player_types.py [TRANSCRIPT]

The heterogeneous player types 1..17 are drawn at random at every rcssserver start; the fake
server's default is the draw of one real start, ``shared/protocol/transcripts/
s1_init_v19.jsonl`` (the default: ``../shared`` beside the checkout, or ``$RCSS_SHARED``).
Each type is written as its ``(player_type ...)`` message reads, in the message's order,
through the project's own codec; ``tests/test_data_files.py`` checks the file against this.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT))

from fakeserver.protocol import PlayerTypeMessage, parse_server_message  # noqa: E402


def default_transcript() -> Path:
    shared = Path(os.environ.get("RCSS_SHARED", ROOT.parent / "shared"))
    return shared / "protocol" / "transcripts" / "s1_init_v19.jsonl"


def player_types(transcript: Path) -> list[dict]:
    """Types 1.. as name -> value, in the order the server sent them."""
    out = []
    for line in transcript.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        raw = rec.get("raw", "")
        if rec.get("dir") != "recv" or not raw.startswith("(player_type"):
            continue
        event = parse_server_message(raw.rstrip("\0"), 19)
        assert isinstance(event, PlayerTypeMessage)
        if event.player_type.id > 0:
            out.append(event.player_type.as_dict())
    return out


def render(transcript: Path) -> str:
    doc = {
        "source": f"rcssserver 19.0.0, {transcript.name} (player types 1..17 of one start)",
        "player_types": player_types(transcript),
    }
    return json.dumps(doc, indent=1) + "\n"


if __name__ == "__main__":
    src = Path(sys.argv[1]) if len(sys.argv) > 1 else default_transcript()
    (HERE / "player_types.json").write_text(render(src), encoding="utf-8")
    print(f"wrote {HERE / 'player_types.json'} from {src}")
