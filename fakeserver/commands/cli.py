"""The ``fakeserver`` command: one CLI, a subcommand per job.

fakeserver serve [--port 6000] [--clock realtime|synch] [server::NAME=VALUE ...] ...
fakeserver feed FILE... [--to TEAM:UNUM] [--wait]
fakeserver status
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

import structlog

__all__ = ["main", "configure_logging"]


def configure_logging(fmt: str = "console", level: str = "info") -> None:
    """structlog to stderr: JSON lines for machines, readable lines for people."""
    processors = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    if fmt == "json":
        processors.append(structlog.processors.JSONRenderer())
    else:
        processors.append(structlog.dev.ConsoleRenderer(colors=sys.stderr.isatty()))
    structlog.configure(
        processors=processors,
        wrapper_class=structlog.make_filtering_bound_logger(getattr(logging, level.upper())),
        logger_factory=structlog.PrintLoggerFactory(file=sys.stderr),
        cache_logger_on_first_use=False,
    )


def _add_control_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--control-host", default="127.0.0.1")
    p.add_argument("--control-port", type=int, default=6010)
    p.add_argument("--control-unix", default=None, help="a Unix socket path instead of TCP")


def _build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fakeserver", description="A fake rcssserver 19 for active case generation."
    )
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser(
        "serve",
        help="run the fake server (UDP 6000) and its control socket",
        description="Run the fake rcssserver. rcssserver-style options "
        "(server::port=6000, player::player_types=7, include=FILE) are accepted too.",
    )
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=None, help="init port (default server::port, 6000)")
    s.add_argument(
        "--clock",
        choices=["realtime", "synch"],
        default=None,
        help="realtime (100 ms cycles) or synch ((think)/(done)); default from server::synch_mode",
    )
    s.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="realtime faster than real time (2 = 50 ms cycles)",
    )
    s.add_argument(
        "--synch-spin",
        type=float,
        default=0.2,
        metavar="MS",
        help="synch mode: read the clients' sockets this long without yielding before "
        "waiting for (done) (default 0.2 ms; 0 never spins)",
    )
    s.add_argument(
        "--case-log",
        default="cases.jsonl",
        help="JSON-lines case log, appended (default cases.jsonl)",
    )
    s.add_argument(
        "--as-observed",
        action="store_true",
        help="give each init the side and unum of the observed player of the next queued sequence",
    )
    s.add_argument(
        "--place",
        action="append",
        default=[],
        metavar="SIDE:UNUM",
        help="give the next init this side (l or r) and unum; repeat for several",
    )
    s.add_argument("--sequences", nargs="*", default=[], help="sequence files to queue at start")
    s.add_argument("--log-format", choices=["console", "json"], default="console")
    s.add_argument("--log-level", default="info")
    _add_control_args(s)

    f = sub.add_parser("feed", help="queue sequence files on a running server")
    f.add_argument("files", nargs="+")
    f.add_argument(
        "--to",
        default=None,
        help="TEAM:UNUM of the client to present them to (default: any free client)",
    )
    f.add_argument("--wait", action="store_true", help="wait until they are done")
    f.add_argument("--timeout", type=float, default=None)
    _add_control_args(f)

    im = sub.add_parser(
        "import", help="traces (.lsf, .jsonl, gzip or not) or case logs to a case base"
    )
    im.add_argument("traces", nargs="+")
    im.add_argument("-o", "--output", required=True, help="the case base to write (JSON lines)")

    mi = sub.add_parser(
        "mine", help="problems of interest in a secondary case base (paper section 4)"
    )
    mi.add_argument("--primary", required=True)
    mi.add_argument("--secondary", required=True)
    mi.add_argument(
        "--threshold",
        type=float,
        required=True,
        help="uncovered: best primary similarity below this",
    )
    mi.add_argument(
        "--rare-below",
        type=float,
        required=True,
        help="rare: action share of the primary below this",
    )
    mi.add_argument("-o", "--output", required=True)

    co = sub.add_parser(
        "connect", help="connecting sequences to problems of interest (Algorithm 1)"
    )
    co.add_argument("--case-base", required=True)
    co.add_argument(
        "--problems", required=True, help="a problems file (fakeserver mine) or a sequence file"
    )
    co.add_argument("--alpha", type=float, default=0.05)
    co.add_argument("--mode", choices=["absolute", "relative"], default="absolute")
    co.add_argument(
        "--context", type=int, default=0, help="real cases before the nearest one, as warm-up"
    )
    co.add_argument("-o", "--output", required=True)

    sq = sub.add_parser(
        "sequence", help="a stretch of an observed episode as a sequence with known answers"
    )
    sq.add_argument("--case-base", required=True)
    sq.add_argument("--episode", required=True)
    sq.add_argument("--from", dest="t_from", type=int, required=True)
    sq.add_argument("--to", dest="t_to", type=int, required=True)
    sq.add_argument("--order", choices=["original", "random", "reverse"], default="original")
    sq.add_argument("--seed", type=int, default=0)
    sq.add_argument(
        "--cut", type=int, default=0, help="cut K cases out of every --every (default 2K)"
    )
    sq.add_argument("--every", type=int, default=None)
    sq.add_argument("--connect", action="store_true", help="bridge the cut gaps with connectors")
    sq.add_argument("--alpha", type=float, default=0.05)
    sq.add_argument("--timing", choices=["follow", "recorded"], default="follow")
    sq.add_argument(
        "--context", type=int, default=0, help="cases before --from as warm-up (not scored)"
    )
    sq.add_argument("--id", default=None)
    sq.add_argument("-o", "--output", required=True)

    de = sub.add_parser("demo", help="the whole loop with a stub agent and built-in sequences")
    de.add_argument("--policy", choices=["memory", "reactive"], default="memory")
    de.add_argument("--version", type=int, default=19)
    de.add_argument("--workdir", default=None, help="where to leave the sequences and the case log")
    de.add_argument("--json", action="store_true")

    ru = sub.add_parser("run", help="daemon, experts, sequences, cases: the loop in one command")
    ru.add_argument(
        "--expert",
        required=True,
        help="a preset (krislet, cmunited, helios, stub-reactive, "
        "stub-memory) or a command template with {host} {port} {team} {unum} {goalie}",
    )
    ru.add_argument("--expert-dir", default=None, help="where the preset's binary is")
    ru.add_argument("--cwd", default=None, help="working directory of the experts")
    ru.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an environment variable for the experts (repeat for several)",
    )
    ru.add_argument("--players", type=int, default=1)
    ru.add_argument("--team", default="Expert")
    ru.add_argument("--goalie-first", action="store_true", help="the first expert plays goalie")
    ru.add_argument(
        "--as-observed",
        action="store_true",
        help="each expert plays the observed player of a sequence, in the observed game's setup",
    )
    ru.add_argument(
        "--restart-between",
        action="store_true",
        help="one sequence file at a time, with the experts restarted before each",
    )
    ru.add_argument("--sequences", nargs="+", required=True)
    ru.add_argument("--clock", choices=["synch", "realtime"], default="synch")
    ru.add_argument("--time-scale", type=float, default=1.0)
    ru.add_argument("--timeout", type=float, default=3600.0)
    ru.add_argument("-o", "--output", required=True, help="the case log")

    ev = sub.add_parser(
        "evaluate", help="precision, recall and F of answers against known solutions"
    )
    ev.add_argument("--answers", required=True, help="a case log of the daemon")
    ev.add_argument(
        "--known",
        nargs="*",
        default=[],
        help="sequence files with the known answers (default: the answers recorded with each case)",
    )
    ev.add_argument(
        "--actions",
        default=None,
        help="comma-separated actions to average over (default: those known)",
    )
    ev.add_argument("--json", action="store_true")
    ev.add_argument(
        "--roles", default="target", help="roles scored (default target; e.g. target,context)"
    )

    st = sub.add_parser("status", help="what a running server is doing")
    st.add_argument("--json", action="store_true")
    _add_control_args(st)
    return ap


def _serve(args, rcss_words: list[str]) -> int:
    import trio

    from ..core.options import OptionError, parse_rcss_options
    from ..daemon.control import handle_request, serve_control
    from ..daemon.daemon import FakeServer, ServeConfig

    configure_logging(args.log_format, args.log_level)
    try:
        options = parse_rcss_options(rcss_words)
    except OptionError as exc:
        print(f"fakeserver serve: {exc}", file=sys.stderr)
        return 2
    sp = options.server
    clock = args.clock or ("synch" if sp["synch_mode"] else "realtime")
    if args.time_scale <= 0:
        print("fakeserver serve: --time-scale must be positive", file=sys.stderr)
        return 2
    if not 0 <= args.synch_spin <= 100:
        print("fakeserver serve: --synch-spin must be between 0 and 100 ms", file=sys.stderr)
        return 2
    place = []
    for p in args.place:
        side, _, unum = p.partition(":")
        if side not in ("l", "r") or not unum.isdigit() or not 1 <= int(unum) <= 11:
            print(
                f"fakeserver serve: --place wants SIDE:UNUM such as l:7, got {p!r}", file=sys.stderr
            )
            return 2
        place.append((side, int(unum)))
    config = ServeConfig(
        host=args.host,
        port=args.port if args.port is not None else sp["port"],
        clock=clock,
        time_scale=args.time_scale,
        case_log=args.case_log,
        options=options,
        as_observed=args.as_observed,
        place=tuple(place),
        synch_spin=args.synch_spin / 1000.0,
    )
    server = FakeServer(config)

    async def run():
        async with trio.open_nursery() as nursery:
            await nursery.start(
                serve_control, server, args.control_host, args.control_port, args.control_unix
            )
            for path in args.sequences:
                reply = await handle_request(server, {"op": "feed", "path": path})
                if not reply["ok"]:
                    print(f"fakeserver serve: {reply['error']}", file=sys.stderr)
                    nursery.cancel_scope.cancel()
                    return
            await server.serve()
            nursery.cancel_scope.cancel()

    try:
        trio.run(run)
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        print(f"fakeserver serve: {exc}", file=sys.stderr)
        return 1
    return 0


def _client(args):
    from ..daemon.control import ControlClient

    try:
        return ControlClient(args.control_host, args.control_port, args.control_unix)
    except OSError as exc:
        where = args.control_unix or f"{args.control_host}:{args.control_port}"
        print(
            f"fakeserver: no server on the control socket {where}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return None


def _feed(args) -> int:
    from pathlib import Path

    client = _client(args)
    if client is None:
        return 1
    ids = []
    with client:
        for path in args.files:
            req = {"op": "feed", "path": str(Path(path).resolve())}
            if args.to:
                req["to"] = args.to
            reply = client.request(req)
            if not reply["ok"]:
                print(f"fakeserver feed: {reply['error']}", file=sys.stderr)
                return 1
            for f in reply["fed"]:
                ids.append(f["sequence"])
                print(f"fed {f['sequence']} ({f['problems']} problems) from {path}")
        if args.wait:
            for sid in dict.fromkeys(ids):
                reply = client.request(
                    {"op": "wait", "sequence": sid, "timeout": args.timeout}, timeout=None
                )
                for f in reply.get("feeds", []):
                    print(
                        f"{f['sequence']}: {f['state']}, {f['presented']}/{f['problems']} presented"
                    )
                if not reply["ok"]:
                    print(f"fakeserver feed: {reply.get('error')}", file=sys.stderr)
                    return 1
    return 0


def _status(args) -> int:
    client = _client(args)
    if client is None:
        return 1
    with client:
        st = client.request({"op": "status"})
    if args.json:
        print(json.dumps(st, indent=2))
        return 0
    print(
        f"port {st['port']}  clock {st['clock']}  cycle {st['cycle']}  time {st['time']}  "
        f"presented {st['presented']}  cases {st['cases']}{'  PAUSED' if st['paused'] else ''}"
    )
    for c in st["clients"]:
        seq = f"{c['sequence']} step {c['step']}" if c["sequence"] else "-"
        print(
            f"  client {c['client']}: {c['team']} {c['side']} {c['unum']} v{c['version']} "
            f"{c['state']:9s} {seq}  silent {c['silent_cycles']}"
        )
    for f in st["feeds"]:
        print(
            f"  feed {f['feed']}: {f['sequence']} {f['state']} {f['presented']}/{f['problems']}"
            f" to {f['to'] or 'any'}"
        )
    return 0


def _import(args) -> int:
    from sequences.case import write_casebase

    from ..bridge.importer import import_any

    cb, reports = import_any(args.traces)
    errors = 0
    for rep in reports:
        actions = ", ".join(f"{k} {v}" for k, v in sorted(rep.actions.items()))
        print(f"{rep.source}: {rep.lines} lines, {rep.cases} cases ({actions})")
        if rep.commands:
            cmds = ", ".join(f"{k} {v}" for k, v in sorted(rep.commands.items()))
            print(
                f"  body commands in the trace: {cmds}; {rep.dropped_second_commands} not first in their cycle"
            )
        for lineno, msg in rep.errors:
            errors += 1
            print(f"  {rep.source}:{lineno}: {msg}", file=sys.stderr)
    write_casebase(args.output, cb)
    print(
        f"wrote {args.output}: {len(cb.episodes)} episodes, {len(cb)} cases"
        + (f"; {errors} bad lines reported above" if errors else "")
    )
    return 0


def _load_casebase(path):
    from sequences.cache import load_casebase
    from sequences.seqfile import SequenceFileError

    try:
        return load_casebase(path)
    except SequenceFileError as exc:
        print(f"fakeserver: {exc}", file=sys.stderr)
        return None


def _mine(args) -> int:
    from sequences.mining import mine, write_problems

    primary = _load_casebase(args.primary)
    secondary = _load_casebase(args.secondary)
    if primary is None or secondary is None:
        return 1
    found = mine(primary, secondary, args.threshold, args.rare_below)
    write_problems(
        args.output,
        found,
        secondary,
        {
            "primary": args.primary,
            "secondary": args.secondary,
            "threshold": args.threshold,
            "rare_below": args.rare_below,
        },
    )
    n_unc = sum("uncovered" in p.reasons for p in found)
    n_rare = sum("rare" in p.reasons for p in found)
    print(
        f"{len(found)} problems of interest in {len(secondary)} secondary cases: "
        f"{n_unc} uncovered (similarity < {args.threshold}), {n_rare} rare (share < {args.rare_below}); wrote {args.output}"
    )
    return 0


def _connect(args) -> int:
    from sequences.build import connect_problems
    from sequences.mining import read_problems
    from sequences.search import CaseIndex
    from sequences.seqfile import SequenceFileError, write_sequences

    cb = _load_casebase(args.case_base)
    if cb is None:
        return 1
    try:
        targets = read_problems(args.problems)
    except (SequenceFileError, OSError) as exc:
        print(f"fakeserver connect: {exc}", file=sys.stderr)
        return 1
    if not 0 < args.alpha <= 1:
        print("fakeserver connect: --alpha must be in (0, 1]", file=sys.stderr)
        return 2
    index = CaseIndex(cb)
    sequences = connect_problems(
        index, [(pid, p) for pid, p, _rec in targets], args.alpha, args.context, args.mode
    )
    write_sequences(args.output, sequences)
    lengths = [len(s) for s in sequences]
    print(
        f"wrote {args.output}: {len(sequences)} sequences, {sum(lengths)} problems"
        + (f" ({min(lengths)}-{max(lengths)} each)" if lengths else "")
    )
    return 0


def _sequence(args) -> int:
    import attrs

    from sequences.build import episode_stretch
    from sequences.seqfile import write_sequences

    cb = _load_casebase(args.case_base)
    if cb is None:
        return 1
    try:
        seq = episode_stretch(
            cb,
            args.episode,
            args.t_from,
            args.t_to,
            args.order,
            args.seed,
            args.cut,
            args.every,
            args.connect,
            args.alpha,
            args.id,
            args.context,
        )
    except (KeyError, ValueError) as exc:
        print(f"fakeserver sequence: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 1
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, timing=args.timing))
    write_sequences(args.output, [seq])
    roles = {}
    for p in seq.problems:
        roles[p.role] = roles.get(p.role, 0) + 1
    print(
        f"wrote {args.output}: {seq.id}, {len(seq)} problems ({', '.join(f'{k} {v}' for k, v in roles.items())})"
    )
    return 0


def _demo(args) -> int:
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


def _run(args, rcss_words) -> int:
    from .run import run_loop

    if not 1 <= args.players <= 22:
        print("fakeserver run: --players must be 1..22", file=sys.stderr)
        return 2
    env = {}
    for item in args.env:
        name, sep, value = item.partition("=")
        if not sep or not name:
            print(f"fakeserver run: --env wants NAME=VALUE, got {item!r}", file=sys.stderr)
            return 2
        env[name] = value
    try:
        run_loop(
            args.expert,
            args.players,
            args.sequences,
            args.output,
            team=args.team,
            expert_dir=args.expert_dir,
            cwd=args.cwd,
            clock=args.clock,
            time_scale=args.time_scale,
            timeout=args.timeout,
            rcss=rcss_words,
            goalie_first=args.goalie_first,
            as_observed=args.as_observed,
            restart_between=args.restart_between,
            env=env,
        )
    except (RuntimeError, ValueError) as exc:
        print(f"fakeserver run: {exc}", file=sys.stderr)
        return 1
    return 0


def _evaluate(args) -> int:
    from sequences.evaluation import evaluate, format_table
    from sequences.seqfile import SequenceFileError, read_sequences

    known = {}
    try:
        for path in args.known:
            for seq in read_sequences(path):
                for i, p in enumerate(seq.problems):
                    if p.answer is not None:
                        known[(seq.id, i)] = p.answer.name
    except SequenceFileError as exc:
        print(f"fakeserver evaluate: {exc}", file=sys.stderr)
        return 1
    from sequences.caselog import read_caselog

    log = read_caselog(args.answers)
    if log.errors:
        print(f"fakeserver evaluate: {log.errors[0]}", file=sys.stderr)
        return 1
    pairs = []
    unmatched = 0
    roles = set(args.roles.split(","))
    for rec in log.cases:
        if rec.role not in roles:
            continue
        if args.known:
            want = known.get((rec.sequence, rec.step))
        else:
            want = None if rec.answer is None else rec.answer.name
        if want is None:
            unmatched += 1
            continue
        pairs.append((want, rec.action.name))
    actions = args.actions.split(",") if args.actions else None
    ev = evaluate(pairs, actions)
    if args.json:
        print(json.dumps({**ev.as_json(), "without_known_answer": unmatched}, indent=2))
    else:
        print(format_table(ev))
        if unmatched:
            print(f"({unmatched} cases had no known answer and were not counted)")
    return 0


def main(argv: list[str] | None = None) -> int:
    from ..core.options import is_rcss_option
    from .alloc import keep_freed_memory

    keep_freed_memory()  # numpy temporaries reuse freed memory instead of faulting pages in
    argv = list(sys.argv[1:] if argv is None else argv)
    rcss_words = [a for a in argv if is_rcss_option(a)]
    rest = [a for a in argv if not is_rcss_option(a)]
    args = _build_parser().parse_args(rest)
    if rcss_words and args.command not in ("serve", "run"):
        print(f"fakeserver {args.command}: rcssserver options only go with serve", file=sys.stderr)
        return 2
    if args.command == "serve":
        return _serve(args, rcss_words)
    if args.command == "feed":
        return _feed(args)
    if args.command == "status":
        return _status(args)
    if args.command == "import":
        return _import(args)
    if args.command == "mine":
        return _mine(args)
    if args.command == "evaluate":
        return _evaluate(args)
    if args.command == "connect":
        return _connect(args)
    if args.command == "demo":
        return _demo(args)
    if args.command == "run":
        return _run(args, rcss_words)
    if args.command == "sequence":
        return _sequence(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
