"""Where the ground truth lives: ``../shared`` beside the checkout, or ``$RCSS_SHARED``."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("RCSS_SHARED", ROOT.parent / "shared"))
TRANSCRIPTS = SHARED / "protocol" / "transcripts"
DATA = SHARED / "data"
TRANSCRIPT_FILES = sorted(TRANSCRIPTS.glob("*.jsonl"))
