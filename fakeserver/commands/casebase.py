"""``fakeserver casebase``: convert a case base between JSON lines, Arrow and Parquet, say
what one holds, and append to an Arrow store without writing it again."""

from __future__ import annotations

import json
import sys
from pathlib import Path

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser("casebase", help="convert, describe or append to a case base (JSON lines, .arrow, .parquet, .lsf)")
    verbs = p.add_subparsers(dest="verb", required=True, metavar="{convert,info,append}")
    c = verbs.add_parser(
        "convert",
        help="write a case base in the form its new name says (.jsonl, .arrow, .parquet; .lsf: a trace "
        "a file an episode, what .lsf-reading learners take, read back by fakeserver import)",
    )
    c.add_argument("source")
    c.add_argument("target")
    c.add_argument("--parts", type=int, default=None, help="of an Arrow store, only its first N appended parts")
    i = verbs.add_parser("info", help="episodes, cases, actions and the game setup of a case base")
    i.add_argument("case_base")
    i.add_argument("--json", action="store_true", help="as one JSON object")
    i.add_argument("--parts", type=int, default=None, help="of an Arrow store, only its first N appended parts")
    a = verbs.add_parser("append", help="add the episodes of traces or case bases to an Arrow store, as a part")
    a.add_argument("store")
    a.add_argument("sources", nargs="+", help="traces, case logs or case bases")


def _fail(msg: str) -> int:
    print(f"fakeserver casebase: {msg}", file=sys.stderr)
    return 1


def _open(path: str, parts: int | None):
    from sequences.store.arrow import is_store, open_store
    from sequences.store.opening import load_casebase

    if parts is None:
        return load_casebase(path, cache=False)
    if parts < 0 or is_store(path) != "arrow":
        raise SystemExit(_fail(f"{path}: --parts is for an Arrow store, and at least 0"))
    return open_store(path, parts=parts).casebase()


def main(args, rcss_words: list[str]) -> int:
    from sequences.store.opening import save_casebase

    if args.verb == "convert":
        if Path(args.source).resolve() == Path(args.target).resolve():
            return _fail(f"{args.target}: the same file as the source")
        cb = _open(args.source, args.parts)
        if args.target.endswith(".lsf"):
            from ..bridge.lsf import write_lsf

            written = write_lsf(Path(args.target), cb)
            for path, e in zip(written, cb.episodes, strict=True):
                print(f"wrote {path}: episode {e.id}, {len(e.cases)} cases")
            return 0
        save_casebase(args.target, cb)
        print(f"wrote {args.target}: {len(cb.episodes)} episodes, {len(cb)} cases")
        return 0
    if args.verb == "info":
        return _info(args, _open(args.case_base, args.parts))
    return _append(args)


def _info(args, cb) -> int:
    from sequences.cases.case import episode_fields
    from sequences.store.arrow import StoredCases, parts_dir

    actions = cb.action_counts()
    stored = bool(cb.episodes) and isinstance(cb.episodes[0].cases, StoredCases)
    info = {
        "case_base": args.case_base,
        "form": "store" if stored else "JSON lines",
        "parts": len(cb.episodes[0].cases.store.files) - 1 if stored else 0,
        "episodes": len(cb.episodes),
        "cases": len(cb),
        "actions": dict(actions.most_common()),
        "play_modes": dict(cb.field_counts("play_mode").most_common()),
        "episode_list": [
            {**episode_fields(e), "cases": len(e.cases),
             "game": None if e.game is None else sorted(json.loads(e.game))}
            for e in cb.episodes
        ],
    }
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    parts = f", {info['parts']} appended parts in {parts_dir(args.case_base)}" if info["parts"] else ""
    print(f"{args.case_base}: {info['form']}{parts}; {info['episodes']} episodes, {info['cases']} cases")
    print("actions: " + ", ".join(f"{k} {v}" for k, v in info["actions"].items()))
    modes = list(info["play_modes"].items())
    more = f" and {len(modes) - 8} more" if len(modes) > 8 else ""
    print("play modes: " + ", ".join(f"{k} {v}" for k, v in modes[:8]) + more)
    shown = info["episode_list"][:20]
    for e in shown:
        game = "game setup: " + ", ".join(e["game"]) if e["game"] else "no game setup"
        print(f"  episode {e['id']}: {e['team']} {e['side']} {e['unum']}, v{e['version']}, {e['cases']} cases; {game}")
    if len(info["episode_list"]) > len(shown):
        print(f"  ... and {len(info['episode_list']) - len(shown)} more episodes (--json lists them all)")
    return 0


def _append(args) -> int:
    from sequences.store.arrow import append_store, is_store

    from ..bridge.importer import import_any

    if is_store(args.store) != "arrow":
        return _fail(f"{args.store}: not an Arrow store (append adds parts to a .arrow store)")
    cb, reports = import_any(args.sources)
    bad = [(rep.source, lineno, msg) for rep in reports for lineno, msg in rep.errors]
    if bad:
        source, lineno, msg = bad[0]
        return _fail(f"{source}:{lineno}: {msg} (nothing appended)")
    empty = [rep.source for rep in reports if rep.cases == 0]
    if empty or not len(cb):
        return _fail(f"{empty[0] if empty else args.sources[0]}: no cases in it (nothing appended)")
    part = append_store(args.store, cb.episodes)
    print(f"appended {len(cb.episodes)} episodes, {len(cb)} cases to {args.store} ({part})")
    return 0
