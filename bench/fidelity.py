"""Fidelity of a recorded stretch presented through the product, for a real agent.

    python bench/fidelity.py --expert cmunited --expert-dir /path/to/orca \\
        --trace ../shared/data/orca_l_7.jsonl.gz --from 300 --to 1100 --runs 2

Only the product's own commands, as a user would run them: ``fakeserver import`` of the trace,
``fakeserver sequence --timing T --context C``, ``fakeserver run --as-observed --clock
realtime`` (``--runs`` times), then each run's cases scored against the recorded answers
(global F over every known action, none and move included), apart for the problems where the
recorded clock stood still and the rest, and how often two runs answered alike. After each
run through the product, the same stretch as an exact replay (``bench/replay.py``: the
recorded server datagrams byte for byte at their recorded times, to the same agent), so that
the product's figure stands beside the recording's own ceiling measured in the same run
(``--replays 0``: none). Prints the figures and writes
``bench/results/fidelity-<episode>.json``.

Real agents are built outside the repo (``docs/experts.md``); CI runs the stub agents instead.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from replay import measure_replay  # noqa: E402
from results_file import write_results  # noqa: E402

from expert_adapters.adapter import spec_from  # noqa: E402
from sequences.cases.caselog import read_caselog  # noqa: E402
from sequences.experiments.evaluation import evaluate  # noqa: E402


def fakeserver(*args: str) -> str:
    cmd = [sys.executable, "-m", "fakeserver", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"fakeserver {args[0]} failed:\n{done.stderr[-2000:]}")
    return done.stdout


def score(cases) -> dict:
    targets = [c for c in cases if c.role == "target" and c.answer is not None]
    stopped = [c for c in targets if c.problem.clock_stopped]
    running = [c for c in targets if not c.problem.clock_stopped]

    def f(cs):
        return None if not cs else round(evaluate([(c.answer.name, c.action.name) for c in cs]).global_f, 3)

    return {
        "targets": len(targets),
        "global_f": f(targets),
        "stopped_clock": {"cases": len(stopped), "global_f": f(stopped)},
        "running_clock": {"cases": len(running), "global_f": f(running)},
        "as_recorded": sum(c.action.name == c.answer.name for c in targets),
    }


def _median(xs: list[float]) -> float:
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else (xs[n // 2 - 1] + xs[n // 2]) / 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--expert", required=True, help="a preset or a command template")
    ap.add_argument("--expert-dir", default=None, help="where a preset's binary is")
    ap.add_argument("--cwd", default=None, help="the experts' working directory (a command template)")
    ap.add_argument("--trace", required=True)
    ap.add_argument("--from", dest="t_from", type=int, default=300)
    ap.add_argument("--to", dest="t_to", type=int, default=1100)
    ap.add_argument("--context", default="30", help="warm-up cases, or 'all'")
    ap.add_argument("--timing", choices=["recorded", "follow"], default="recorded")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--replays", type=int, default=None,
                    help="exact replays of the recording, one after each run (default: as many as --runs; 0: none)")  # fmt: skip
    ap.add_argument("--team", default=None, help="the expert's team name (default: the trace's)")
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("rcss", nargs="*", help="server::NAME=VALUE options for the daemon")
    args = ap.parse_args(argv)

    work = Path(args.workdir or tempfile.mkdtemp(prefix="fidelity-"))
    work.mkdir(parents=True, exist_ok=True)
    cb = work / "cb.jsonl"
    fakeserver("import", str(Path(args.trace).resolve()), "-o", str(cb))
    episode = Path(args.trace).name.split(".")[0]
    team = args.team or json.loads(cb.read_text().splitlines()[1])["team"]
    seq = work / "stretch.jsonl"
    fakeserver(
        "sequence", "--case-base", str(cb), "--episode", episode, "--from", str(args.t_from),
        "--to", str(args.t_to), "--timing", args.timing, "--context", str(args.context),
        "-o", str(seq),
    )  # fmt: skip
    spec = spec_from(args.expert, args.expert_dir, args.cwd)
    template = spec.template.replace("{dir}", spec.directory)  # the replay formats the rest
    n_replays = args.runs if args.replays is None else args.replays
    runs, replays = [], []
    for k in range(max(args.runs, n_replays)):
        if k >= args.runs:
            replays.append(measure_replay(Path(args.trace).resolve(), template, spec.cwd, args.t_from, args.t_to, team))
            continue
        log = work / f"cases-{k + 1}.jsonl"
        log.unlink(missing_ok=True)
        started = time.monotonic()
        fakeserver(
            "run", "--expert", args.expert, *(["--expert-dir", args.expert_dir] if args.expert_dir else []),
            *(["--cwd", args.cwd] if args.cwd else []),
            "--team", team, "--as-observed", "--clock", "realtime", "--time-scale", str(args.time_scale),
            "--sequences", str(seq), "-o", str(log), *args.rcss,
        )  # fmt: skip
        cases = read_caselog(log).cases
        runs.append({"log": str(log), "seconds": round(time.monotonic() - started, 1), **score(cases)})
        runs[-1]["_actions"] = [(c.step, c.action.name) for c in cases if c.role == "target"]
        if k < n_replays:  # the ceiling, side by side with the run
            replays.append(measure_replay(Path(args.trace).resolve(), template, spec.cwd, args.t_from, args.t_to, team))
    agreement = None
    if len(runs) >= 2:
        a, b = dict(runs[0]["_actions"]), dict(runs[1]["_actions"])
        common = sorted(set(a) & set(b))
        agreement = {"cases": len(common), "same": sum(a[s] == b[s] for s in common)}
    for r in runs:
        r.pop("_actions")
    result = {
        "expert": args.expert,
        "trace": Path(args.trace).name,
        "stretch": [args.t_from, args.t_to],
        "context": args.context,
        "timing": args.timing,
        "time_scale": args.time_scale,
        "runs": runs,
        "run_to_run": agreement,
        "exact_replays": [{k: v for k, v in r.items() if k != "misses"} for r in replays],
    }
    for i, r in enumerate(runs, 1):
        print(
            f"run {i}: global F {r['global_f']} over {r['targets']} targets "
            f"({r['as_recorded']} as recorded); stopped clock {r['stopped_clock']['global_f']} "
            f"over {r['stopped_clock']['cases']}, running {r['running_clock']['global_f']} over "
            f"{r['running_clock']['cases']}; {r['seconds']} s"
        )
    for i, r in enumerate(replays, 1):
        print(f"exact replay {i}: global F {r['global_f']} over {r['cycles']} cycles ({r['as_recorded']} as recorded); "
              f"{r['seconds']} s")  # fmt: skip
    if runs and replays:
        product = sorted(r["global_f"] for r in runs if r["global_f"] is not None)
        ceiling = sorted(r["global_f"] for r in replays)
        result["product_against_replay"] = {"product": product, "replay": ceiling,
                                            "median_gap": round(_median(ceiling) - _median(product), 3)}  # fmt: skip
        print(f"product {product} against its exact replay {ceiling}: the replay's median "
              f"{result['product_against_replay']['median_gap']:+.3f} above the product's")  # fmt: skip
    if agreement:
        print(
            f"run to run: {agreement['same']} / {agreement['cases']} "
            f"({agreement['same'] / agreement['cases']:.3f})"
        )
    write_results(f"fidelity-{episode}-{args.timing}.json", result, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
