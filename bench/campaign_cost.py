"""What a campaign costs, in CPU and wall time, split between our processes and the expert's:
a whole ``fakeserver experiment`` command run as a user runs it, its process tree sampled.

    python bench/campaign_cost.py --players 1 4 -- connecting --case-base h7.jsonl --runs 2 \
        --per-run 100 --method runin --expert helios --expert-dir BIN --cwd BIN --as-observed \
        --clock synch --no-game-logs

Everything after ``--`` is the ``fakeserver experiment`` command line but ``--players`` and
``-o`` (each player count runs the same campaign in a folder of its own, one after the other
in this run, so that their figures compare side by side). The process tree is read from
/proc every 20 ms: a process whose command line names the expert's binary (``--expert-bin``,
by default the preset's: ``sample_player`` for helios) is the expert's, every other one ours
(the CLI, the daemon, its workers, the stubs if the expert is a stub). The whole tree's CPU
is also taken from ``getrusage(RUSAGE_CHILDREN)`` once the command ended (exact for what was
waited for); the difference to the sampled sum is what short-lived processes took between
samples, counted as ours.

Prints, per player count: problems, presenting seconds and problems/s (from the campaign's
``presentation.json``), the command's wall seconds and its ratio to presenting, the CPU
seconds of ours and of the expert and their ratio, and each condition's share answered as
known; writes bench/results/campaign_cost.json. Loopback only; each command is bounded by
``--timeout``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from results_file import write_results  # noqa: E402

EXPERT_BINARIES = {"helios": "sample_player", "cmunited": "orcaclient", "trilearn": "trilearn_player"}


class TreeSampler:
    """The CPU seconds (user + system) of every process under ``root``, by pid, the last
    value read of each, with its command line; read every ``period`` seconds on a thread."""

    def __init__(self, root: int, period: float = 0.02) -> None:
        self.root = root
        self.period = period
        self.cpu: dict[int, float] = {}
        self.cmd: dict[int, str] = {}
        self._tick = os.sysconf("SC_CLK_TCK")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _stats(self) -> dict[int, tuple[int, float]]:
        out = {}
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            try:
                fields = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            out[int(d)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / self._tick)
        return out

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            stats = self._stats()
            mine = {self.root}
            changed = True
            while changed:  # the tree under root (parents before children need not hold)
                changed = False
                for pid, (ppid, _) in stats.items():
                    if ppid in mine and pid not in mine:
                        mine.add(pid)
                        changed = True
            for pid in mine:
                if pid in stats:
                    self.cpu[pid] = stats[pid][1]
                    if pid not in self.cmd:
                        try:
                            raw = Path(f"/proc/{pid}/cmdline").read_bytes()
                            self.cmd[pid] = raw.replace(b"\0", b" ").decode("utf-8", "replace")
                        except OSError:
                            self.cmd[pid] = "?"

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def run_one(fs: Path, argv: list[str], players: int, folder: Path, expert_bin: str, timeout: float) -> dict:
    cmd = [str(fs), "experiment", *argv, "--players", str(players), "-o", str(folder)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sampler = TreeSampler(proc.pid)
    try:
        out, _ = proc.communicate(timeout=timeout)
    finally:
        sampler.stop()
        if proc.poll() is None:
            proc.kill()
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    total = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"the campaign failed ({proc.returncode}):\n{out[-3000:]}")
    expert = sum(c for p, c in sampler.cpu.items() if expert_bin in sampler.cmd.get(p, ""))
    sampled = sum(sampler.cpu.values())
    ours = max(total, sampled) - expert
    by_kind: dict[str, float] = {}
    for p, c in sampler.cpu.items():
        text = sampler.cmd.get(p, "")
        kind = (
            "expert" if expert_bin in text
            else "daemon" if " serve " in f" {text} "
            else "worker" if "multiprocessing" in text
            else "cli" if p == proc.pid
            else "other"
        )  # fmt: skip
        by_kind[kind] = by_kind.get(kind, 0.0) + c
    pres = json.loads((folder / "presentation.json").read_text())
    report = json.loads((folder / "report.json").read_text())
    known = {
        k.split("/", 1)[1]: round(v.get("agreement") or 0.0, 3)
        for k, v in report.get("scores", {}).items()
        if isinstance(v, dict) and "/" in k
    }
    return {
        "players": players,
        "problems": pres["problems"],
        "presenting_s": round(pres["seconds"], 2),
        "problems_per_s": round(pres["problems"] / pres["seconds"], 1) if pres["seconds"] else None,
        "wall_s": round(wall, 2),
        "wall_over_presenting": round(wall / pres["seconds"], 2) if pres["seconds"] else None,
        "cpu_ours_s": round(ours, 2),
        "cpu_expert_s": round(expert, 2),
        "ours_over_expert": round(ours / expert, 2) if expert else None,
        "cpu_by_process": {k: round(v, 2) for k, v in sorted(by_kind.items())},
        "unsampled_s": round(max(0.0, total - sampled), 2),
        "answered_as_known": known,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--players", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--expert-bin", default=None, help="a name in the expert's command line")
    ap.add_argument("--timeout", type=float, default=3600.0)
    ap.add_argument("--keep", default=None, help="leave the campaigns in this folder")
    ap.add_argument("--name", default="campaign_cost", help="the results file's name")
    ap.add_argument("rest", nargs=argparse.REMAINDER, help="-- and the experiment's arguments")
    args = ap.parse_args()
    argv = args.rest[1:] if args.rest[:1] == ["--"] else args.rest
    if not argv:
        ap.error("give the experiment's arguments after --")
    expert = argv[argv.index("--expert") + 1] if "--expert" in argv else ""
    expert_bin = args.expert_bin or EXPERT_BINARIES.get(expert, "expert_adapters.stub")
    fs = Path(sys.executable).with_name("fakeserver")
    work = Path(args.keep or tempfile.mkdtemp(prefix="bench-campaign-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        for n in args.players:
            folder = work / f"players-{n}"
            shutil.rmtree(folder, ignore_errors=True)
            row = run_one(fs, argv, n, folder, expert_bin, args.timeout)
            rows.append(row)
            print(json.dumps(row), flush=True)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    print()
    print("| players | problems | presenting problems/s | wall / presenting | CPU ours / expert (s) | ratio | answered as known |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        known = ", ".join(f"{k} {v}" for k, v in r["answered_as_known"].items())
        print(
            f"| {r['players']} | {r['problems']} | {r['problems_per_s']} | {r['wall_over_presenting']} "
            f"| {r['cpu_ours_s']} / {r['cpu_expert_s']} | {r['ours_over_expert']} | {known} |"
        )
    write_results(f"{args.name}.json", {"argv": argv, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
