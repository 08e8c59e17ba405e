"""The ``fakeserver`` command: one CLI, one module per subcommand.

Each subcommand's module has ``add_parser(sub)`` and ``main(args, rcss_words) -> int``;
:data:`SUBCOMMANDS` lists them in the order ``fakeserver --help`` shows them. rcssserver-style
options (``server::NAME=VALUE``) are taken out of the arguments first: they go to ``serve``
and ``run`` only.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from sequences.cases.seqfile import SequenceFileError

__all__ = ["main", "SUBCOMMANDS"]

#: subcommand -> its module under fakeserver.commands
SUBCOMMANDS = {
    "serve": "serve",
    "feed": "feed",
    "import": "importing",
    "casebase": "casebase",
    "mine": "mine",
    "connect": "connect",
    "sequence": "sequence",
    "demo": "demo",
    "run": "run",
    "evaluate": "evaluate",
    "status": "status",
    "observe": "observe",
    "imitate": "imitate",
    "acquire": "acquire",
    "experiment": "experiment",
    "plot": "plot",
    "gamelog": "gamelog",
}
#: the subcommands that take rcssserver-style options
TAKES_RCSS_OPTIONS = ("serve", "run", "sequence", "acquire", "experiment", "gamelog")


def _build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser: every subcommand's (``fakeserver --help``), or ``only`` that one's:
    a command imports its own module, not all seventeen (a third of a second, in every
    daemon and campaign started)."""
    ap = argparse.ArgumentParser(
        prog="fakeserver", description="A fake rcssserver 19 for active case generation."
    )
    sub = ap.add_subparsers(dest="command", required=True)
    for name, module in SUBCOMMANDS.items():
        if only is None or name == only:
            import_module(f"{__package__}.{module}").add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    from ..core.options import is_rcss_option
    from .alloc import keep_freed_memory

    keep_freed_memory()  # numpy temporaries reuse freed memory instead of faulting pages in
    argv = list(sys.argv[1:] if argv is None else argv)
    rcss_words = [a for a in argv if is_rcss_option(a)]
    rest = [a for a in argv if not is_rcss_option(a)]
    first = rest[0] if rest else None
    args = _build_parser(first if first in SUBCOMMANDS else None).parse_args(rest)
    if rcss_words and args.command not in TAKES_RCSS_OPTIONS:
        print(f"fakeserver {args.command}: rcssserver options only go with serve, run, sequence, acquire, experiment and gamelog", file=sys.stderr)
        return 2
    module = import_module(f"{__package__}.{SUBCOMMANDS[args.command]}")
    try:
        return module.main(args, rcss_words)
    except (OSError, SequenceFileError, EOFError, ValueError) as exc:
        # what a command could not read or write: one line naming the file, no traceback
        line = error_line(exc)
        if line is None:
            raise
        print(f"fakeserver {args.command}: {line}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"fakeserver {args.command}: interrupted", file=sys.stderr)
        return 130


def error_line(exc: BaseException) -> str | None:
    """The one line that says what went wrong with a file, or None for an error that is no
    file's (a bug: its traceback is shown)."""
    from sequences.cases.storage import OutputError, describe_error

    if isinstance(exc, (OutputError, SequenceFileError)):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {describe_error(exc)}"
    if isinstance(exc, OSError):
        return describe_error(exc)
    return None


if __name__ == "__main__":
    sys.exit(main())
