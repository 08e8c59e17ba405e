"""Case bases at the paper's scale and ten times beyond: importing, opening, searching.

Side by side, in one run, with the JSON-lines design before the store (a checkout of it
given by ``--old DIR``, e.g. ``git worktree add /tmp/old f6e79a3~1``), each figure a median
of ``--repeat`` fresh processes:

* **import**: ``fakeserver import`` of the shared helios-base game (3,858 cases): ``-o
  cb.arrow`` against the old ``-o cb.jsonl``;
* **150,462 cases** (the helios-base game and 38 copies of its episode under other names):
  opening the case base and building the search (``load_casebase`` + ``CaseIndex``), seconds
  and resident memory (anonymous: beyond the mapped file; and the file pages touched), the
  old from JSON lines (first time) and from its ``.npz`` cache; ``fakeserver imitate
  --offline`` with the game as test set (3,848 labelled cases);
* **1,500,000 cases** (``--big``), made as ``bench/search.py`` makes its case base (the three
  shared traces and copies with every seen object's distance x (1 + N(0, 3%)) and direction
  + N(0, 2 deg)), column by column: opening; the nearest case (median over ``--queries``
  perturbed cases of the base, the case itself excluded) and its top-1 agreement with the
  exact search (every case bounded, then scored best bound first: what brute force gives);
  an ``imitate`` decision (k 1 and 5), median and p99.

Writes bench/results/casebase.json.

    python bench/casebase.py --old /tmp/old [--repeat 3] [--big 1500000] [--queries 200]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(os.environ.get("BENCH_ROOT", Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/search.py's jitter
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
HELIOS = DATA / "helios_base_l_7.lsf.gz"


def _rss() -> dict:
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(("RssAnon", "RssFile", "VmHWM")):
            k, v = line.split(":")
            out[k] = round(int(v.split()[0]) / 1024, 1)
    return out


# ------------------------------------------------------------------------------ child measures


def child_open(path: str) -> dict:
    t0 = time.perf_counter()
    from fakeserver.commands.common import load_casebase
    from sequences.store.search import CaseIndex

    t1 = time.perf_counter()
    cb = load_casebase(path)
    t2 = time.perf_counter()
    index = CaseIndex(cb)
    t3 = time.perf_counter()
    return {"import_s": t1 - t0, "open_s": t2 - t1, "index_s": t3 - t2, "total_s": t3 - t1, "cases": len(index), **_rss()}


def child_search(path: str, queries: int, reference: int) -> dict:
    import numpy as np
    from search import jitter  # bench/search.py's: what its case base's copies are made with

    from sequences.active.imitation import Imitator
    from sequences.store.opening import load_casebase
    from sequences.store.search import CaseIndex

    t0 = time.perf_counter()
    index = CaseIndex(load_casebase(path))
    opened = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    picks = rng.choice(len(index), size=queries, replace=False)
    qs = []
    for i in picks:
        c = index.cases[int(i)]
        qs.append((int(i), jitter(c.scene, rng), index.teams[int(i)]))
    fast, sims = [], []
    for i, scene, team in qs:
        s = time.perf_counter()
        got = index.nearest(scene, team, exclude={i})
        fast.append(1000 * (time.perf_counter() - s))
        sims.append(got[0].similarity)
    agree, ref_ms = 0, []
    for n, (i, scene, team) in enumerate(qs[:reference]):
        s = time.perf_counter()
        ref = index.exact_nearest(scene, team, exclude={i})
        ref_ms.append(1000 * (time.perf_counter() - s))
        agree += abs(ref[0].similarity - sims[n]) < 1e-9
    decide = {}
    for k in (1, 5):
        imitator = Imitator(index, threshold=0.8, k=k)
        times = []
        for _i, scene, team in qs:
            s = time.perf_counter()
            imitator.decide(scene, team)
            times.append(1000 * (time.perf_counter() - s))
        times.sort()
        decide[f"k{k}"] = {"median_ms": statistics.median(times), "p99_ms": times[int(0.99 * (len(times) - 1))]}
    fast.sort()
    return {
        "cases": len(index), "open_and_index_s": opened,
        "nearest_median_ms": statistics.median(fast), "nearest_p99_ms": fast[int(0.99 * (len(fast) - 1))],
        "reference_median_ms": statistics.median(ref_ms) if ref_ms else None,
        "top1_agreement": f"{agree}/{len(ref_ms)}", "top1_agreement_pct": 100.0 * agree / max(1, len(ref_ms)),
        "decide": decide, **_rss(),
    }


# ------------------------------------------------------------------------------ building bases


def build_copies(out_json: Path, out_arrow: Path, copies: int) -> int:
    """The helios-base game and ``copies - 1`` copies of its episode under other names."""
    import attrs

    from fakeserver.bridge.importer import import_trace
    from sequences.cases.case import CaseBase, write_casebase
    from sequences.store.arrow import write_store

    e, _ = import_trace(HELIOS)
    eps = [e] + [
        attrs.evolve(e, id=f"{e.id}~{k}", cases=tuple(attrs.evolve(c, episode=f"{e.id}~{k}") for c in e.cases))
        for k in range(1, copies)
    ]
    cb = CaseBase(tuple(eps))
    write_casebase(out_json, cb)
    write_store(out_arrow, cb)
    return len(cb)


def build_big(out: Path, n: int, seed: int = 0) -> int:
    """``bench/search.py``'s case base at ``n`` cases, made column by column."""
    import numpy as np
    import pyarrow as pa

    from fakeserver.bridge.importer import import_trace
    from sequences.cases.case import CaseBase
    from sequences.store.index import index_columns
    from sequences.store.schema import casebase_table, episode_meta, store_metadata

    base = CaseBase(tuple(import_trace(DATA / f)[0] for f in (
        "turn_last_seen_ball_carleton_1.lsf.gz", "krislet_small_1.lsf", "helios_base_l_7.lsf.gz")))
    table = casebase_table(base)
    rows_team = [e.team for e in base.episodes for _ in e.cases]
    rng = np.random.default_rng(seed)
    see = table.column("see").combine_chunks()
    vals = see.values
    names = [f.name for f in vals.type]
    episodes, batches, group, total, copy = [], [], [], 0, 0
    while total < n:
        take = min(len(table), n - total)
        t = table.slice(0, take)
        if copy:
            dist = vals.field("dist").to_numpy(zero_copy_only=False)
            direction = vals.field("dir").to_numpy(zero_copy_only=False)
            dist = np.round(dist * (1 + rng.normal(0, 0.03, len(dist))), 1)
            direction = np.round(direction + rng.normal(0, 2.0, len(direction))).astype(float)
            children = [vals.field(k) for k in names]
            children[names.index("dist")] = pa.array(dist, from_pandas=True)
            children[names.index("dir")] = pa.array(direction)
            new_see = pa.ListArray.from_arrays(see.offsets, pa.StructArray.from_arrays(children, fields=list(vals.type)),
                                               type=see.type, mask=pa.compute.invert(see.is_valid()))
            eid = pa.array([f"{x}~{copy}" for x in table.column("episode").to_pylist()])
            t = table.set_column(table.schema.get_field_index("see"), "see", new_see)
            t = t.set_column(0, "episode", eid)
            for k, arr in index_columns(new_see, rows_team).items():
                t = t.set_column(t.schema.get_field_index(k), k, arr)
            t = t.slice(0, take)
        start = total
        for e in base.episodes:
            m = min(len(e.cases), take - (total - start))
            if m <= 0:
                break
            eid = e.id if not copy else f"{e.id}~{copy}"
            meta = episode_meta(e, total)
            meta.update(id=eid, cases=m)
            episodes.append(meta)
            total += m
        group.append(t)
        if len(group) == 16 or total >= n:
            batches.append(pa.concat_tables(group).combine_chunks())
            group = []
        copy += 1
    schema = table.schema.with_metadata(store_metadata(episodes))
    with pa.OSFile(str(out), "wb") as fh, pa.ipc.new_file(fh, schema) as w:
        for b in batches:
            w.write_table(b.replace_schema_metadata(schema.metadata))
    return total


# ------------------------------------------------------------------------------ the parent


def _child(root: Path, *args) -> dict:
    env = dict(os.environ, BENCH_ROOT=str(root), PYTHONPATH=str(root))
    r = subprocess.run([sys.executable, __file__, "--child", *map(str, args)], env=env, capture_output=True,
                       text=True, timeout=3600)
    if r.returncode:
        raise SystemExit(f"child {args} failed: {r.stderr[-2000:]}")
    return json.loads(r.stdout.splitlines()[-1])


def _cli_seconds(root: Path, *args) -> float:
    env = dict(os.environ, PYTHONPATH=str(root))
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "fakeserver", *map(str, args)], env=env, capture_output=True,
                       text=True, timeout=3600, cwd=root)
    if r.returncode:
        raise SystemExit(f"fakeserver {args} failed: {r.stderr[-2000:]}")
    return time.perf_counter() - t


def experiment_start(root: Path, case_base: Path, folder: Path, limit: float = 600.0) -> float:
    """Seconds from starting ``fakeserver experiment connecting`` over ``case_base`` (the
    reactive stub as the expert, synch clock) until its first case record is on file."""
    import shutil

    shutil.rmtree(folder, ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = [sys.executable, "-m", "fakeserver", "experiment", "connecting", "--case-base", str(case_base),
           "--runs", "1", "--per-run", "5", "--expert", "stub-reactive", "--clock", "synch", "-o", str(folder)]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)  # its daemon and experts go with it
    try:
        while time.perf_counter() - t < limit:
            for log in (folder / "cases").glob("*.jsonl") if (folder / "cases").is_dir() else ():
                with open(log, "rb") as fh:
                    if b'"kind":"case"' in fh.read():
                        return time.perf_counter() - t
            if proc.poll() is not None:
                raise SystemExit(f"the experiment ended first: {proc.stderr.read().decode()[-1500:]}")
            time.sleep(0.05)
        raise SystemExit(f"no case record within {limit} s")
    finally:
        import signal

        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _med(xs):
    return round(statistics.median(xs), 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, default=None, help="a checkout of the design before the store")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--copies", type=int, default=39)
    ap.add_argument("--big", type=int, default=1_500_000, help="0: skip the big case base")
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--reference", type=int, default=100, help="queries also run by the exact search")
    ap.add_argument("--work", type=Path, default=None, help="where the case bases are made (a temporary folder)")
    ap.add_argument("--child", nargs="+", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        what, *rest = args.child
        out = child_open(rest[0]) if what == "open" else child_search(rest[0], int(rest[1]), int(rest[2]))
        print(json.dumps(out))
        return
    new = Path(__file__).resolve().parents[1]
    work = args.work or Path(tempfile.mkdtemp(prefix="casebase-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    res: dict = {"repeat": args.repeat}
    # import, side by side
    imp = {"new_arrow": [], "old_jsonl": [], "new_jsonl": []}
    for _ in range(args.repeat):
        imp["new_arrow"].append(_cli_seconds(new, "import", HELIOS, "-o", work / "h.arrow"))
        imp["new_jsonl"].append(_cli_seconds(new, "import", HELIOS, "-o", work / "h-new.jsonl"))
        if args.old:
            imp["old_jsonl"].append(_cli_seconds(args.old, "import", HELIOS, "-o", work / "h-old.jsonl"))
    res["import_s"] = {k: _med(v) for k, v in imp.items() if v}
    print(f"import of the helios-base game: .arrow {res['import_s']['new_arrow']} s, .jsonl {res['import_s']['new_jsonl']} s"
          + (f"; before: {res['import_s']['old_jsonl']} s" if args.old else ""))
    # 150,462 cases
    cj, ca = work / "cb150.jsonl", work / "cb150.arrow"
    n = build_copies(cj, ca, args.copies)
    res["cases"] = n
    new_open = [_child(new, "open", ca) for _ in range(args.repeat)]
    res["open_new"] = {k: _med([r[k] for r in new_open]) for k in new_open[0]}
    print(f"{n} cases, the store: open {res['open_new']['open_s']} s, open + index {res['open_new']['total_s']} s, "
          f"{res['open_new']['RssAnon']} MB anonymous + {res['open_new']['RssFile']} MB of mapped file")
    if args.old:
        cold = _child(args.old, "open", cj)  # JSON lines, then its .npz is written
        warm = [_child(args.old, "open", cj) for _ in range(args.repeat)]
        res["open_old_json"] = cold
        res["open_old_npz"] = {k: _med([r[k] for r in warm]) for k in warm[0]}
        print(f"  before: JSON lines {cold['total_s']:.1f} s, from the .npz {res['open_old_npz']['total_s']} s, "
              f"{res['open_old_npz']['RssAnon']} MB anonymous")
    off = {"new": [], "old": [], "new_evaluation": [], "old_evaluation": []}
    for _ in range(max(1, args.repeat - 2)):
        for who, root, cb_path in (("new", new, ca), ("old", args.old, cj)):
            if root is None:
                continue
            rep = work / f"offline-{who}.json"
            off[who].append(_cli_seconds(root, "imitate", "--offline", "--case-base", cb_path, "--test", HELIOS, "--json", rep))
            off[f"{who}_evaluation"].append(json.loads(rep.read_text())["seconds"])
    res["imitate_offline_s"] = {k: _med(v) for k, v in off.items() if v}
    res["experiment_start_s"] = round(experiment_start(new, ca, work / "camp-150"), 2)
    print(f"  experiment connecting presents its first problem {res['experiment_start_s']} s after it is started")
    o = res["imitate_offline_s"]
    print(f"  imitate --offline, the game's 3,858 cases as test set: {o['new']} s in all, {o['new_evaluation']} s evaluating"
          + (f"; before {o['old']} s, {o['old_evaluation']} s evaluating" if args.old else ""))
    if args.big:
        big = work / "cb-big.arrow"
        t = time.perf_counter()
        nb = build_big(big, args.big)
        res["big_build_s"] = round(time.perf_counter() - t, 1)
        res["big_file_mb"] = round(big.stat().st_size / 2**20)
        opens = [_child(new, "open", big) for _ in range(args.repeat)]
        res["big_open"] = {k: _med([r[k] for r in opens]) for k in opens[0]}
        res["big_search"] = _child(new, "search", big, args.queries, args.reference)
        s = res["big_search"]
        res["big_experiment_start_s"] = round(experiment_start(new, big, work / "camp-big"), 2)
        print(f"{nb} cases ({res['big_file_mb']} MB): experiment connecting presents its first problem "
              f"{res['big_experiment_start_s']} s after it is started")
        print(f"{nb} cases ({res['big_file_mb']} MB): open {res['big_open']['open_s']} s, open + index "
              f"{res['big_open']['total_s']} s, {res['big_open']['RssAnon']} MB anonymous; nearest median "
              f"{s['nearest_median_ms']:.2f} ms (p99 {s['nearest_p99_ms']:.2f}), top-1 agreement with the exact "
              f"search {s['top1_agreement']}; decision k1 p99 {s['decide']['k1']['p99_ms']:.2f} ms, "
              f"k5 p99 {s['decide']['k5']['p99_ms']:.2f} ms")
    out = new / "bench" / "results" / "casebase.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
