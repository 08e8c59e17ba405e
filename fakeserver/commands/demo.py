"""``fakeserver demo``: the paper in miniature on a fresh machine, with nothing to download.

:func:`run_demo` (the default): the memory stub agent is observed playing two small
simulated games (:mod:`expert_adapters.simulation`: the case base the package makes itself),
then the paper's ordering and connecting experiments (``fakeserver experiment``) are run on
that case base with the memory stub as the expert, at small scale; it prints the Table-1
comparison and where the reports and plots are, and checks every answer against what the
policy must answer offline, shown the same problems in the same order (any difference is a
daemon fault).

:func:`run_loop_demo` (``fakeserver demo --loop``): the loop in its plainest form.

1. A built-in sequence set, made here from the field model: a player near the centre circle
   sees the ball come towards it, lose it for a few cycles behind its back and find it again,
   and dribble it towards the goal; plus a connecting sequence (Algorithm 1) from the first
   problem to the last.
2. The daemon (synch mode, ephemeral ports on 127.0.0.1), a stub agent process with the
   memory policy, the sequences fed, the answers logged as cases.
3. The answers the policy must give, computed offline on what the wire shows, against the
   logged ones: per-action precision, recall, F and the global F (1.0 unless the daemon got
   something wrong).
"""

from __future__ import annotations

import io
import json
import math
import shlex
import sys
import tempfile
from pathlib import Path

import attrs

from expert_adapters.policies import answers, make_policy
from sequences.cases.caselog import read_caselog
from sequences.cases.problem import Problem, Sequence, SequenceHeader
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.connecting.connectors import connectors
from sequences.experiments.evaluation import evaluate, format_table

from ..bridge.render import wire_scene
from ..bridge.view import see_from

__all__ = ["demo_sequences", "wire_scene", "run_demo", "run_loop_demo", "replay_offline"]


def _scene(x: float, y: float, body: float, ball: tuple[float, float] | None) -> Scene:
    """A player at (x, y) facing ``body`` degrees, and the ball at a global position."""
    objects = list(see_from(x, y, body, version=19, synch_see=True, view_width="narrow"))
    if ball is not None:
        dx, dy = ball[0] - x, ball[1] - y
        d = math.hypot(dx, dy)
        a = (math.degrees(math.atan2(dy, dx)) - body + 180.0) % 360.0 - 180.0
        if abs(a) < 30.0 or d < 3.0:
            objects.append(
                SeenObject(
                    "ball",
                    close=abs(a) >= 30.0,
                    dist=round(d, 1),
                    dir=float(round(a)),
                    dist_chg=0.0,
                    dir_chg=0.0,
                )
            )
    landmarks = [o for o in objects if o.kind != "ball"]
    balls = [o for o in objects if o.kind == "ball"]
    lines = [o for o in landmarks if o.kind == "line"]
    flags = [o for o in landmarks if o.kind != "line"]
    return Scene(tuple(flags + balls + lines), BodySense(view_width="narrow", capacity=130600.0))


def demo_sequences() -> list[Sequence]:
    seqs = []
    # 1: the ball comes towards a player standing at (-10, 0) facing the right goal
    probs = [
        Problem(_scene(-10.0, 0.0, 0.0, (10.0 - k * 0.7, 3.0 - k * 0.1)), 100 + k, "play_on")
        for k in range(28)
    ]
    seqs.append(Sequence(SequenceHeader("demo-approach", made_by="demo"), tuple(probs)))
    # 2: the ball is lost behind the player for a few cycles, then found again
    probs = []
    for k in range(30):
        body = 0.0 if k < 8 or k >= 16 else 100.0  # looking away in the middle
        probs.append(Problem(_scene(0.0, 5.0, body, (6.0, 8.0)), 200 + k, "play_on"))
    seqs.append(Sequence(SequenceHeader("demo-lost-ball", made_by="demo"), tuple(probs)))
    # 3: dribbling: the ball stays at the player's feet while it moves up the field
    probs = [
        Problem(_scene(10.0 + k, -2.0, 0.0, (10.6 + k, -2.0 + 0.1 * (k % 3))), 300 + k, "play_on")
        for k in range(24)
    ]
    seqs.append(Sequence(SequenceHeader("demo-dribble", made_by="demo"), tuple(probs)))
    # 4: Algorithm 1 from the start of the first to the end of the third
    start, end = seqs[0].problems[0], attrs.evolve(seqs[2].problems[-1], role="target")
    bridge = connectors(attrs.evolve(start, role="context"), end, 0.05)
    seqs.append(
        Sequence(
            SequenceHeader("demo-connect", made_by="demo", alpha=0.05),
            (attrs.evolve(start, role="context"), *bridge.problems()),
        )
    )
    return seqs


def _with_answers(seqs: list[Sequence], policy_name: str, version: int) -> list[Sequence]:
    """The known answers: the policy's, offline, on what the wire shows, in feed order, as
    player 1 (the stub connects alone: rcssserver's first number)."""
    policy = make_policy(policy_name, "l", 1)
    flat = [wire_scene(p.scene, version) for s in seqs for p in s.problems]
    acts = iter(answers(policy, flat))
    return [
        attrs.evolve(s, problems=tuple(attrs.evolve(p, answer=next(acts)) for p in s.problems))
        for s in seqs
    ]


def run_loop_demo(
    policy: str = "memory",
    version: int = 19,
    out=None,
    workdir: Path | None = None,
    timeout: float = 60.0,
) -> dict:
    """Run the loop; print the cases and F; return the evaluation as JSON-ready data."""
    out = sys.stdout if out is None else out
    from sequences.cases.seqfile import write_sequences

    from .engine import ExpertSettings
    from .run import run_loop

    workdir = Path(workdir or tempfile.mkdtemp(prefix="fakeserver-demo-"))
    workdir.mkdir(parents=True, exist_ok=True)
    seqs = _with_answers(demo_sequences(), policy, version)
    seq_file = workdir / "demo_sequences.jsonl"
    write_sequences(seq_file, seqs)
    case_log = workdir / "cases.jsonl"
    print(
        f"sequences: {seq_file} ({len(seqs)} sequences, {sum(len(s) for s in seqs)} problems)",
        file=out,
    )
    stub = (
        f"{shlex.quote(sys.executable)} -m expert_adapters.stub --host {{host}} --port {{port}} "
        f"--team {{team}} --policy {policy} --version {version} --max-seconds {timeout}"
    )
    print(f"expert: the {policy} stub agent, protocol version {version}", file=out)
    run_loop(
        ExpertSettings(stub, team="Stub", clock="synch", timeout=timeout),
        [str(seq_file)],
        str(case_log),
        progress=False,
        out=io.StringIO(),
        logdir=str(workdir / "logs"),
    )
    cases = read_caselog(case_log).cases
    print(f"cases: {case_log} ({len(cases)} cases)", file=out)
    print(
        f"{'sequence':16s} {'step':>4s} {'role':10s} {'answered':14s} {'must answer':14s}", file=out
    )
    for c in cases[:: max(1, len(cases) // 20)]:
        got = " ".join([c.action.name, *(f"{a:g}" for a in c.action.args)])
        want = " ".join([c.answer.name, *(f"{a:g}" for a in c.answer.args)])
        print(f"{c.sequence:16s} {c.step:4d} {c.role:10s} {got:14s} {want:14s}", file=out)
    ev = evaluate([(c.answer.name, c.action.name) for c in cases])
    exact = sum(c.action == c.answer for c in cases)
    print(format_table(ev), file=out)
    print(f"answers equal to the policy's own, arguments included: {exact}/{len(cases)}", file=out)
    return {**ev.as_json(), "exact": exact, "workdir": str(workdir)}


def replay_offline(folders: list[Path], policy: str, version: int = 19) -> tuple[int, int]:
    """(answers equal to the policy's own, answers): each expert's cases of the campaigns, in
    the order it was shown them, replayed through a fresh policy (as a stub process starts)."""
    from sequences.cases.caselog import read_caselog

    by_client: dict = {}
    for folder in folders:
        for path in sorted((Path(folder) / "cases").glob("attempt-*.jsonl")):
            for rec in read_caselog(path).cases:
                by_client.setdefault((str(folder), path.name, rec.client.team, rec.client.unum), []).append(rec)
    same = total = 0
    for recs in by_client.values():
        recs.sort(key=lambda r: (r.feed, r.step))
        unum = recs[0].client.unum  # each stub plays the slot it was placed at
        want = answers(make_policy(policy, "l", unum), [wire_scene(r.problem.scene, version) for r in recs])
        same += sum(w == r.action for w, r in zip(want, recs, strict=True))
        total += len(recs)
    return same, total


#: the demo's scale: simulated games, ordering runs, connecting runs x sequences a run
DEMO_SCALE = {"games": 2, "cycles": 600, "ordering_runs": 3, "connecting_runs": 5, "per_run": 40}


def run_demo(
    policy: str = "memory",
    workdir: Path | None = None,
    players: int = 1,
    out=None,
    timeout: float = 300.0,
    seed: int = 0,
) -> dict:
    """The paper in miniature: ordering and connecting with the ``policy`` stub as the expert,
    on the case base of that stub observed in simulated games. The reports' data, and the
    offline check."""
    out = sys.stdout if out is None else out
    import time

    from expert_adapters.simulation import observed_case_base
    from sequences.cases.case import write_casebase
    from sequences.experiments.designs import PAPER_TABLE1

    from .engine import ExpertSettings
    from .experiment import run_campaign
    from .experiment_report import table1_lines, write_report

    t0 = time.monotonic()
    workdir = Path(workdir or tempfile.mkdtemp(prefix="fakeserver-demo-"))
    workdir.mkdir(parents=True, exist_ok=True)
    sc = DEMO_SCALE
    cb = observed_case_base(policy, sc["games"], sc["cycles"], seed)
    cb_path = workdir / "casebase.jsonl"
    write_casebase(cb_path, cb)
    counts = cb.action_counts()
    print(
        f"case base: {cb_path}: the {policy} stub observed in {sc['games']} simulated games, "
        f"{len(cb)} cases ({', '.join(f'{n} {a}' for a, n in counts.most_common())})",
        file=out,
    )
    # as observed: each stub plays the observed player (its number decides how it searches)
    expert = ExpertSettings(
        f"stub-{policy}", players=players, team="Stub", clock="synch", timeout=timeout, as_observed=True
    )
    base = {"seed": seed, "case_base": str(cb_path.resolve())}
    designs = {
        "ordering": {"experiment": "ordering", **base, "runs": sc["ordering_runs"], "max_cases": None},
        "connecting": {
            "experiment": "connecting", **base, "runs": sc["connecting_runs"], "per_run": sc["per_run"],
            "alpha": 0.05, "window": 20, "remove": [1, 10], "score": "last", "mode": "absolute",
        },
    }
    scores: dict = {}
    presented = 0
    for name, design in designs.items():
        print(f"experiment {name}: the {policy} stub as the expert, {players} in one daemon, synch clock", file=out)
        data = run_campaign(design, cb, workdir / name, expert, progress=True, out=out)
        scores.update(data["scores"])
        presented += data["presentation"]["problems"]
    same, total = replay_offline([workdir / n for n in designs], policy)
    meta = {"experiment": "ordering and connecting (the demo)", "expert": f"stub-{policy}", "players": players,
            "clock": "synch", "case_base": str(cb_path), "seed": seed}
    write_report(workdir, scores, meta, {"problems": presented})
    print("", file=out)
    print("\n".join(table1_lines(scores)), file=out)
    print("", file=out)
    order = [scores[k]["paper_f"]["mean"] for k in ("ordering/original", "connecting/with", "connecting/without", "ordering/random")]
    paper = [PAPER_TABLE1[k] for k in (("ordering", "original"), ("connecting", "with"), ("connecting", "without"), ("ordering", "random"))]
    print(
        "as in the paper, original > with connecting > without > random: "
        + ("yes" if all(a > b for a, b in zip(order, order[1:], strict=False)) else "no")
        + f" (here {' > '.join(f'{v:.3f}' for v in order)}; paper {' > '.join(f'{v:.2f}' for v in paper)})",
        file=out,
    )
    print(f"answers equal to the policy's own on the same problems in the same order: {same}/{total}", file=out)
    from .plots import where

    print(f"report: {workdir / 'report.md'} ({where(workdir)}); each experiment's in {workdir}/<name>/", file=out)
    print(f"{presented} problems presented, {time.monotonic() - t0:.1f} s in all", file=out)
    return {"scores": scores, "exact": same, "cases": total, "workdir": str(workdir), "order": order}


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the paper in miniature: ordering and connecting with a stub expert")
    p.add_argument("--policy", choices=["memory", "reactive"], default="memory")
    p.add_argument("--players", type=int, default=1, help="stub experts in one daemon (1..22)")
    p.add_argument("--loop", action="store_true", help="the plain loop instead: built-in sequences, one stub")
    p.add_argument("--version", type=int, default=19, help="protocol version of the stub (--loop)")
    p.add_argument("--workdir", default=None, help="where to leave the case base, campaigns and report")
    p.add_argument("--json", action="store_true")


def main(args, rcss_words: list[str]) -> int:
    buf = io.StringIO() if args.json else sys.stdout
    if not 1 <= args.players <= 22:
        print("fakeserver demo: --players must be 1..22", file=sys.stderr)
        return 2
    try:
        if args.loop:
            result = run_loop_demo(args.policy, args.version, out=buf, workdir=args.workdir)
            ok = result["global_f"] == 1.0
        else:
            result = run_demo(args.policy, args.workdir, args.players, out=buf)
            ok = result["exact"] == result["cases"]
    except (RuntimeError, ValueError) as exc:
        print(f"fakeserver demo: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
    return 0 if ok else 1
