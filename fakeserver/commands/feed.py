"""``fakeserver feed``: queue sequence files on a running server, and wait for them."""

from __future__ import annotations

import sys

from .common import add_control_args, control_client

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser("feed", help="queue sequence files on a running server")
    p.add_argument("files", nargs="+")
    p.add_argument(
        "--to",
        default=None,
        help="TEAM:UNUM of the client to present them to (default: any free client)",
    )
    p.add_argument("--wait", action="store_true", help="wait until they are done")
    p.add_argument("--timeout", type=float, default=None)
    p.add_argument(
        "--hold",
        type=int,
        default=1,
        metavar="K",
        help="show each problem for K cycles and take the first answer over them after its see",
    )
    p.add_argument(
        "--inline",
        action="store_true",
        help="send the files' lines, not their names: for a server that cannot read this "
        "machine's files (in a container, elsewhere); 64 MiB a file at most",
    )
    add_control_args(p)


def _inline(path) -> dict | None:
    """The feed request that carries the file's text (gzip or not, as the server reads it)."""
    from fakeserver.daemon.control import MAX_LINE
    from sequences.cases.seqfile import SequenceFileError
    from sequences.cases.textfiles import read_file_text

    try:
        text = read_file_text(path)
    except SequenceFileError as exc:
        print(f"fakeserver feed: {exc}", file=sys.stderr)
        return None
    if len(text) > MAX_LINE // 2:  # a request is one line: JSON escaping may double it
        print(f"fakeserver feed: {path}: over {MAX_LINE // 2 >> 20} MiB, too large to send inline; "
              "put it where the server can read it and feed its path", file=sys.stderr)
        return None
    return {"op": "feed", "sequence": text, "source": str(path)}


def main(args, rcss_words: list[str]) -> int:
    from pathlib import Path

    for path in args.files:  # what can be said without the server: the file is not there
        p = Path(path)
        if not p.is_file():
            why = "is a directory, not a file" if p.is_dir() else "no such file"
            print(f"fakeserver feed: {path}: {why}", file=sys.stderr)
            return 1
    client = control_client(args)
    if client is None:
        return 1
    ids = []
    with client:
        for path in args.files:
            req = _inline(path) if args.inline else {"op": "feed", "path": str(Path(path).resolve())}
            if req is None:
                return 1
            if args.to:
                req["to"] = args.to
            if args.hold != 1:
                req["hold"] = args.hold
            try:  # a large file takes the server a while to read: as long as it takes
                reply = client.request(req, timeout=args.timeout)
            except TimeoutError:
                print(f"fakeserver feed: {path}: no answer in {args.timeout:g} s", file=sys.stderr)
                return 1
            except OSError as exc:
                print(f"fakeserver feed: {path}: {exc.strerror or exc}", file=sys.stderr)
                return 1
            if not reply["ok"]:
                print(f"fakeserver feed: {reply['error']}", file=sys.stderr)
                return 1
            for f in reply["fed"]:
                ids.append(f["sequence"])
                print(f"fed {f['sequence']} ({f['problems']} problems) from {path}")
        if args.wait:
            for sid in dict.fromkeys(ids):
                try:
                    reply = client.request(
                        {"op": "wait", "sequence": sid, "timeout": args.timeout}, timeout=None
                    )
                except OSError as exc:
                    print(f"fakeserver feed: waiting for {sid}: {exc}", file=sys.stderr)
                    return 1
                for f in reply.get("feeds", []):
                    print(
                        f"{f['sequence']}: {f['state']}, {f['presented']}/{f['problems']} presented"
                    )
                if not reply["ok"]:
                    print(f"fakeserver feed: {reply.get('error')}", file=sys.stderr)
                    return 1
    return 0
