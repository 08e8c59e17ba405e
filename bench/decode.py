"""Decoding a sequence file's problem lines: the checked reader the daemon uses against
msgspec (issue #25 asks it to be measured for speed and for the messages users get).

    python bench/decode.py [--problems 3000]

For the shared helios-base game's recorded problems (real sees of about 14 objects):

* ``json + checks``: ``json.loads`` and ``problem_from_json`` (what ``fakeserver feed`` runs
  on every line: the problem built, every field checked, ``file:line: field`` on an error);
* ``orjson + checks``: the same checks after ``orjson.loads``;
* ``msgspec``: ``msgspec.json.decode`` straight into typed structs of the same schema (the
  structure and types checked, not the domain's ranges and names; no domain objects made).

Prints us a problem (medians of 5 rounds) and the error message each gives for the same bad
field; writes ``bench/results/decode.json``. msgspec is not a dependency: install it to run
this (``pip install msgspec``).
"""


import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def _schema():
    import msgspec

    class Seen(msgspec.Struct, forbid_unknown_fields=True):
        id: str
        dist: float | None = None
        dir: float | None = None
        dist_chg: float | None = None
        dir_chg: float | None = None
        body: float | None = None
        head: float | None = None
        point_dir: float | None = None
        action: str | None = None

    class Body(msgspec.Struct, forbid_unknown_fields=True):
        view_quality: str
        view_width: str
        stamina: float
        effort: float
        speed: float
        capacity: float | None = None
        speed_dir: float | None = None
        head_angle: float | None = None
        counters: dict[str, int] = {}
        arm: list | None = None
        focus_target: list | None = None
        tackle: list | None = None
        collision: list | None = None
        foul: list | None = None
        focus_point: list | None = None
        focus_count: int | None = None

    class Heard(msgspec.Struct, forbid_unknown_fields=True):
        sender: str
        message: str | None = None
        direction: float | None = None
        team: str | None = None
        unum: int | None = None
        offset_ms: float | None = None

    class Answer(msgspec.Struct, forbid_unknown_fields=True):
        name: str
        args: list[float | str] = []
        others: list[list] = []

    class ProblemLine(msgspec.Struct, forbid_unknown_fields=True):
        kind: str
        step: int
        role: str
        time: int
        play_mode: str
        see: list[Seen] | None
        body: Body
        hear: list[Heard] = []
        answer: Answer | None = None
        clock_stopped: bool = False
        see_offset_ms: float | None = None
        cycle_ms: float | None = None
        since_init_ms: float | None = None
        answer_offset_ms: float | None = None

    return msgspec.json.Decoder(ProblemLine)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=3000)
    args = ap.parse_args()
    try:
        decoder = _schema()
    except ImportError:
        print("msgspec is not installed (pip install msgspec)")
        return 1
    import msgspec
    import orjson
    from cycle import _sequence_text

    from sequences.cases.seqfile import Where, problem_from_json

    lines = _sequence_text(args.problems).splitlines()[1:]
    raw = [x.encode() for x in lines]

    def checked_json():
        for i, line in enumerate(lines):
            problem_from_json(json.loads(line), Where("<bench>", i + 2), i)

    def checked_orjson():
        for i, line in enumerate(raw):
            problem_from_json(orjson.loads(line), Where("<bench>", i + 2), i)

    def typed():
        for line in raw:
            decoder.decode(line)

    out = {}
    for name, fn in (("json + checks", checked_json), ("orjson + checks", checked_orjson), ("msgspec", typed)):
        rounds = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn()
            rounds.append((time.perf_counter() - t0) / len(lines) * 1e6)
        out[name] = round(statistics.median(rounds), 2)
        print(f"{name:>16}: {out[name]:7.2f} us a problem")
    bad = json.loads(lines[10])
    bad["body"]["stamina"] = "full"
    text = json.dumps(bad)
    messages = {}
    try:
        problem_from_json(json.loads(text), Where("seq.jsonl", 12), 10)
    except ValueError as exc:
        messages["checked"] = str(exc)
    try:
        decoder.decode(text.encode())
    except msgspec.ValidationError as exc:
        messages["msgspec"] = f"seq.jsonl:12: {exc}"
    for k, v in messages.items():
        print(f"{k:>16}: {v}")
    path = ROOT / "bench" / "results" / "decode.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"us_a_problem": out, "messages": messages}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
