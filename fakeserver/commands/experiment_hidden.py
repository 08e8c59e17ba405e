"""``experiment hidden-state``: pairs of cases that look alike and were answered otherwise
(the paper's hidden state), listed in a report."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sequences.cases.storage import write_output

__all__ = ["hidden_command"]


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver experiment: {msg}", file=sys.stderr)
    return code


def hidden_command(args) -> int:
    from sequences.experiments.designs import answers_case_base, hidden_state

    from .common import load_casebase
    from .experiment_report import write_report

    if (args.case_base is None) == (args.answers is None):
        return _fail("give --case-base CB or --answers CAMPAIGN...")
    if not 0.0 < args.bound <= 1.0:
        return _fail("--bound is a similarity in (0, 1]")
    if args.case_base is not None:
        cb = load_casebase(args.case_base)
        if cb is None:
            return 1
        source = args.case_base
    else:
        logs = []
        for f in args.answers:
            if not (Path(f) / "cases").is_dir():
                return _fail(f"{f} is not a campaign folder (no cases/)")
            from sequences.cases.caselog import read_caselog

            logs += [read_caselog(p) for p in sorted((Path(f) / "cases").glob("attempt-*.jsonl"))]
        cb = answers_case_base(logs)
        source = ", ".join(args.answers)
    pairs = hidden_state(cb, args.bound, args.limit, args.sample, args.seed)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    listed = [_pair_json(cb, p) for p in pairs]
    meta = {
        "experiment": "hidden-state",
        "case_base": source,
        "bound": args.bound,
        "sample": args.sample,
        "seed": args.seed,
    }
    write_output((out / "campaign.json"), json.dumps({"design": meta}, indent=1) + "\n")
    write_report(out, {}, meta, None, listed)
    print(
        f"{len(pairs)} pairs above {args.bound:g} answered differently; report: {out / 'report.md'}"
    )
    for n, h in enumerate(listed[:10], 1):
        print(
            f"{n:3d}. {h['similarity']:.3f}  {h['a']['key']} {h['a']['action']:6s} / {h['b']['key']} {h['b']['action']}"
        )
    return 0


def _scene_text(scene) -> str:
    if scene.objects is None:
        return "(no see)"
    parts = []
    for o in scene.objects:
        if o.kind in ("line",):
            continue
        name = o.kind + ("" if not o.marker else " " + " ".join(map(str, o.marker)))
        parts.append(f"{name} {o.dist if o.dist is not None else '?'} m {o.dir:g} deg")
    return "; ".join(parts[:12]) + (f" (+{len(parts) - 12} more)" if len(parts) > 12 else "")


def _pair_json(cb, p) -> dict:
    def side(c):
        before = cb.episode(c.episode).predecessors(c.index, 3)
        return {
            "key": c.key,
            "time": c.time,
            "action": " ".join([c.action.name, *(f"{a:g}" for a in c.action.args)]),
            "before": ", ".join(b.action.name for b in before),
            "scene": _scene_text(c.scene),
        }

    return {"similarity": p.similarity, "a": side(p.a), "b": side(p.b)}
