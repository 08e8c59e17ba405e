"""``fakeserver demo``: the whole loop on a fresh machine, with nothing to download.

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
from sequences.caselog import read_caselog
from sequences.connectors import connectors
from sequences.evaluation import evaluate, format_table
from sequences.problem import Problem, Sequence, SequenceHeader
from sequences.scene import BodySense, Scene, SeenObject

from ..bridge.render import wire_scene
from ..bridge.view import see_from

__all__ = ["demo_sequences", "wire_scene", "run_demo"]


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
    """The known answers: the policy's, offline, on what the wire shows, in feed order."""
    policy = make_policy(policy_name)
    flat = [wire_scene(p.scene, version) for s in seqs for p in s.problems]
    acts = iter(answers(policy, flat))
    return [
        attrs.evolve(s, problems=tuple(attrs.evolve(p, answer=next(acts)) for p in s.problems))
        for s in seqs
    ]


def run_demo(
    policy: str = "memory",
    version: int = 19,
    out=sys.stdout,
    workdir: Path | None = None,
    timeout: float = 60.0,
) -> dict:
    """Run the loop; print the cases and F; return the evaluation as JSON-ready data."""
    from sequences.seqfile import write_sequences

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
        stub,
        1,
        [str(seq_file)],
        str(case_log),
        team="Stub",
        clock="synch",
        timeout=timeout,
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


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the whole loop with a stub agent and built-in sequences")
    p.add_argument("--policy", choices=["memory", "reactive"], default="memory")
    p.add_argument("--version", type=int, default=19)
    p.add_argument("--workdir", default=None, help="where to leave the sequences and the case log")
    p.add_argument("--json", action="store_true")


def main(args, rcss_words: list[str]) -> int:
    import io

    from .demo import run_demo

    buf = io.StringIO() if args.json else sys.stdout
    try:
        result = run_demo(args.policy, args.version, out=buf, workdir=args.workdir)
    except RuntimeError as exc:
        print(f"fakeserver demo: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
    return 0 if result["global_f"] == 1.0 else 1
