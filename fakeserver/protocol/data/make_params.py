"""Writes ``params.json`` beside it: rcssserver 19.0.0's parameter tables as the codec sends them.

    python fakeserver/protocol/data/make_params.py [--check]

Made from three sources, each for what it can tell:

* rcssserver's help output (``shared/protocol/server_help.txt``, ``player_help.txt``): every
  option's name, type and default;
* ``registration.json`` beside this script, read from rcssserver's source: the protocol
  version each parameter is registered with, which are never sent by name, the type and
  default of the few the help does not list, the v7 positional order and the player_type keys;
* the recorded init transcripts (``shared/protocol/transcripts/s1_init_v*.jsonl``), against
  which the result is checked: for every recorded version 8+, the names sent by name and
  their order; for v7, the number of positional values; and every value the recording's
  command line left at its default.

``--check`` writes nothing and exits 1 when ``params.json`` is not what the sources make.
``../shared`` beside the checkout is read, or ``$RCSS_SHARED``.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]

_TYPES = {"<INTEGER>": "int", "<REAL>": "float", "<on|off|true|false|1|0|>": "bool"}
#: values that differ from the default in every recording (log paths, a random draw)
_VARIES = {"random_seed", "game_log_dir", "text_log_dir", "keepaway_log_dir", "game_logging",
           "text_logging", "keepaway_logging"}  # fmt: skip


def shared_dir() -> Path:
    return Path(os.environ.get("RCSS_SHARED", ROOT.parent / "shared"))


def read_help(path: Path, module: str) -> dict[str, tuple[str, object]]:
    """name -> (type, default) of every ``module::name`` option in a help output."""
    out: dict[str, tuple[str, object]] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        m = re.match(rf"\s+{module}::(\w+)=(.*)$", line)
        if not m:
            continue
        form = m.group(2).strip()
        value = None
        for nxt in lines[i + 1 :]:  # the description may come first
            if re.match(rf"\s+{module}::", nxt):
                break
            v = re.match(r"\s+current value: (.*)$", nxt)
            if v:
                value = v.group(1).strip()
                break
        if form.startswith("'"):
            out[m.group(1)] = ("str", (value or "").strip("'"))
        elif form in _TYPES and value is not None:
            kind = _TYPES[form]
            out[m.group(1)] = (kind, _value(kind, value))
    return out


def _value(kind: str, text: str) -> object:
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    if kind == "bool":
        return text in ("on", "true", "1")
    return text


def tables(shared: Path) -> dict:
    """The tables as ``params.json`` holds them (not yet checked)."""
    reg = json.loads((HERE / "registration.json").read_text(encoding="utf-8"))
    proto = shared / "protocol"
    helps = {
        "server": read_help(proto / "server_help.txt", "server"),
        "player": read_help(proto / "player_help.txt", "player"),
    }

    def rows(module: str) -> list[list]:
        out = []
        for r in reg[f"{module}_params"]:
            name = r["name"]
            kind, default = (r["type"], r["default"]) if "type" in r else helps[module][name]
            out.append([name, kind, default, r["version"], r.get("named", True)])
        return out

    return {
        "source": "rcssserver 19.0.0: help output, registration.json (its source), "
        "checked against the recorded init transcripts by make_params.py",
        "server_params": rows("server"),
        "player_params": rows("player"),
        "server_param_v7_fields": reg["server_param_v7_fields"],
        "player_param_v7_fields": reg["player_param_v7_fields"],
        "player_type_keys": reg["player_type_keys"],
        "default_player_type": reg["default_player_type"],
    }


def _recorded(transcript: Path, head: str) -> tuple[list[str], str]:
    """The recording's command line and the first message starting with ``head``."""
    cmd: list[str] = []
    for line in transcript.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if rec.get("kind") == "meta" and "server_cmd" in rec:
            cmd = rec["server_cmd"]
        elif rec.get("dir") == "recv" and rec.get("raw", "").startswith(head):
            return cmd, rec["raw"].rstrip("\0")
    raise ValueError(f"{transcript.name}: no {head} message")


def check(doc: dict, shared: Path) -> list[str]:
    """Every disagreement between the tables and the recorded transcripts."""
    problems = []
    tdir = shared / "protocol" / "transcripts"
    for module in ("server", "player"):
        rows = doc[f"{module}_params"]
        head = f"({module}_param"
        for path in sorted(tdir.glob("s1_init_v*.jsonl")):
            m = re.match(r"s1_init_v(\d+)\.jsonl$", path.name)
            if not m:
                continue
            version = int(m.group(1))
            cmd, raw = _recorded(path, head) if version >= 7 else ([], "")
            if version < 7:
                continue
            set_on_cmd = {w.split("::", 1)[1].split("=")[0] for w in cmd if w.startswith(f"{module}::")}
            if version == 7:
                values = raw[len(head) :].rstrip(")").split()
                want = len(doc[f"{module}_param_v7_fields"])
                if len(values) != want:
                    problems.append(f"{path.name}: {len(values)} positional values, the table has {want}")
                continue
            pairs = re.findall(r"\((\w+) ((?:\"[^\"]*\")|[^()\s]+)\)", raw)
            sent = [name for name, _ in pairs]
            want = sorted(r[0] for r in rows if r[3] <= version and r[4])
            if sent != want:
                extra = sorted(set(sent) - set(want))
                missing = sorted(set(want) - set(sent))
                problems.append(f"{path.name}: {module}_param names differ: recorded only {extra}, table only {missing}")
            defaults = {r[0]: r for r in rows}
            for name, text in pairs:
                if name in _VARIES or name in set_on_cmd or name not in defaults:
                    continue
                _, kind, default, _, _ = defaults[name]
                got = _value(kind, text.strip('"')) if kind != "bool" else text == "1"
                if kind == "float" and isinstance(got, float) and f"{got:g}" == f"{default:g}":
                    continue
                if got != default:
                    problems.append(f"{path.name}: {name} recorded {text}, table default {default!r}")
    _, raw = _recorded(tdir / "s1_init_v19.jsonl", "(player_type (id 0)")
    for key, value in doc["default_player_type"]:
        m = re.search(rf"\({key} ([^()\s]+)\)", raw)
        if m is None or float(m.group(1)) != float(value):
            problems.append(f"s1_init_v19.jsonl: player_type 0 {key} recorded {m and m.group(1)}, table {value}")
    return problems


def render(doc: dict) -> str:
    return json.dumps(doc, indent=1) + "\n"


def main(argv: list[str]) -> int:
    shared = shared_dir()
    doc = tables(shared)
    problems = check(doc, shared)
    for p in problems:
        print(f"make_params: {p}", file=sys.stderr)
    if problems:
        return 1
    target = HERE / "params.json"
    if "--check" in argv:
        same = target.exists() and target.read_text(encoding="utf-8") == render(doc)
        print(f"{target}: {'as the sources make it' if same else 'differs from what the sources make'}")
        return 0 if same else 1
    target.write_text(render(doc), encoding="utf-8")
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
