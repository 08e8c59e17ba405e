"""The ceiling: an exact replay of a recording to a real agent, beside the product's figure.

    python bench/replay.py --expert "./orcaclient -file client.conf -file orca.conf \\
        -file server.conf -host {host} -port {port} -team_name {team}" --cwd ~/orca \\
        --trace ../shared/data/orca_l_7.jsonl.gz --from 300 --to 1100

Not the product: a plain tool that answers the agent's init from a dedicated port and then
sends the recording's server datagrams again, byte for byte, at their recorded times after
the agent's init. The replay is imported as a recording is (``fakeserver import``'s pairing
rule: a cycle's action is the first body command after its sense_body), and each cycle's
action is scored against the recorded one
with the project's evaluation (global F over every action, none and move included), for the
cycles whose time is in ``--from``..``--to``. ``bench/fidelity.py`` is the same stretch through
the product. Prints the figures and writes ``bench/results/replay-<episode>.json``.
"""

from __future__ import annotations

import argparse
import json
import selectors
import shlex
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.bridge.importer import import_trace  # noqa: E402
from fakeserver.bridge.trace import open_text  # noqa: E402
from sequences.experiments.evaluation import evaluate  # noqa: E402


def recorded(path: Path) -> list[dict]:
    with open_text(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def actions_of(trace: Path) -> list[tuple[int, str]]:
    """(time, action) of each cycle of a trace, by ``fakeserver import``'s pairing rule."""
    episode, _report = import_trace(trace)
    return [(c.time, c.action.name) for c in episode.cases]


def replay(rows: list[dict], template: str, cwd: str | None, team: str, until_s: float, unum: int = 1,
           goalie: str = "") -> list:  # fmt: skip
    """Run the agent against the recording; returns the replayed stream (t, dir, raw)."""
    init_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    init_sock.bind(("127.0.0.1", 0))
    port = init_sock.getsockname()[1]
    cmd = shlex.split(template.format(host="127.0.0.1", port=port, team=team, unum=unum, goalie=goalie))
    agent = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)  # fmt: skip
    stream: list[tuple[float, str, str]] = []
    try:
        init_sock.settimeout(20)
        data, addr = init_sock.recvfrom(65536)
        t0 = time.monotonic()
        stream.append((0.0, "c2s", data.split(b"\0", 1)[0].decode("latin-1")))
        t_init = next(r["t"] for r in rows if r["dir"] == "c2s")
        dedicated = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dedicated.bind(("127.0.0.1", 0))
        dedicated.connect(addr)
        dedicated.setblocking(False)
        sel = selectors.DefaultSelector()
        sel.register(dedicated, selectors.EVENT_READ)
        for r in rows:
            if r["dir"] != "s2c":
                continue
            due = t0 + (r["t"] - t_init)
            if due - t0 > until_s:
                break
            while True:  # take the agent's commands until the datagram is due
                left = due - time.monotonic()
                if left <= 0:
                    break
                for _key, _ev in sel.select(min(left, 0.002) if left > 0.002 else 0):
                    try:
                        data = dedicated.recv(65536)
                    except OSError:
                        continue
                    stream.append((time.monotonic() - t0, "c2s", data.split(b"\0", 1)[0].decode("latin-1")))
                if left <= 0.002:
                    while time.monotonic() < due:
                        pass
                    break
            dedicated.send(r["raw"].encode("latin-1") + b"\0")
            stream.append((time.monotonic() - t0, "s2c", r["raw"]))
    finally:
        agent.terminate()
        try:
            agent.wait(timeout=5)
        except subprocess.TimeoutExpired:
            agent.kill()
        init_sock.close()
    return stream


def recorded_unum(rows: list[dict]) -> int:
    """The recorded player's number, from the server's init reply (1 where there is none)."""
    for r in rows:
        if r["dir"] == "s2c" and r["raw"].startswith(("(init ", "(reconnect ")):
            words = r["raw"].strip("()").split()
            if len(words) >= 3 and words[2].isdigit():
                return int(words[2])
    return 1


def measure_replay(trace: Path, template: str, cwd: str | None, t_from: int, t_to: int, team: str | None = None,
                   keep: Path | None = None) -> dict:  # fmt: skip
    """One exact replay of ``trace``'s stretch ``t_from``..``t_to`` to the agent
    ``template`` starts: its figures (global F over every action against the recording,
    cycles as recorded, the misses)."""
    rows = recorded(trace)
    team = team or rows[0]["raw"].split()[1]
    want = actions_of(trace)
    last = max(i for i, (t, _a) in enumerate(want) if t <= t_to)
    sb_times = [r["t"] for r in rows if r["dir"] == "s2c" and r["raw"].startswith("(sense_body ")]
    until = sb_times[min(last + 1, len(sb_times) - 1)] - next(r["t"] for r in rows if r["dir"] == "c2s")
    started = time.monotonic()
    stream = replay(rows, template, cwd, team, until + 0.05, unum=recorded_unum(rows))
    with tempfile.TemporaryDirectory() as tmp:  # the replay as a proxy recording, imported
        replayed = keep or Path(tmp) / "replay.jsonl"
        replayed.write_text("".join(json.dumps({"t": t, "dir": d, "raw": raw}) + "\n" for t, d, raw in stream))
        got = actions_of(replayed)
    kept = [(w[0], w[1], g[1]) for w, g in zip(want, got, strict=False) if t_from <= w[0] <= t_to]
    pairs = [(w, g) for _t, w, g in kept]
    return {
        "trace": trace.name,
        "stretch": [t_from, t_to],
        "cycles": len(pairs),
        "as_recorded": sum(a == b for a, b in pairs),
        "global_f": round(evaluate(pairs).global_f, 3),
        "seconds": round(time.monotonic() - started, 1),
        "misses": [{"time": t, "recorded": w, "answered": g} for t, w, g in kept if w != g],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--expert", required=True, help="a command template with {host} {port} {team}")
    ap.add_argument("--cwd", default=None)
    ap.add_argument("--trace", required=True, help="a .jsonl(.gz) recording with arrival times")
    ap.add_argument("--from", dest="t_from", type=int, default=300)
    ap.add_argument("--to", dest="t_to", type=int, default=1100)
    ap.add_argument("--team", default=None)
    ap.add_argument("--keep", default=None, help="write the replayed stream here (a .jsonl recording)")
    args = ap.parse_args(argv)
    result = measure_replay(Path(args.trace), args.expert, args.cwd, args.t_from, args.t_to, args.team,
                            Path(args.keep) if args.keep else None)  # fmt: skip
    print(f"exact replay: global F {result['global_f']} over {result['cycles']} cycles "
          f"({result['as_recorded']} as recorded), {result['seconds']} s")  # fmt: skip
    out = ROOT / "bench" / "results" / f"replay-{Path(args.trace).name.split('.')[0]}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
