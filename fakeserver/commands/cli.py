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

__all__ = ["main", "SUBCOMMANDS"]

#: subcommand -> its module under fakeserver.commands
SUBCOMMANDS = {
    "serve": "serve",
    "feed": "feed",
    "import": "importing",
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
}
#: the subcommands that take rcssserver-style options
TAKES_RCSS_OPTIONS = ("serve", "run", "sequence", "acquire", "experiment")


def _build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fakeserver", description="A fake rcssserver 19 for active case generation."
    )
    sub = ap.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS.values():
        import_module(f"{__package__}.{module}").add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    from ..core.options import is_rcss_option
    from .alloc import keep_freed_memory

    keep_freed_memory()  # numpy temporaries reuse freed memory instead of faulting pages in
    argv = list(sys.argv[1:] if argv is None else argv)
    rcss_words = [a for a in argv if is_rcss_option(a)]
    rest = [a for a in argv if not is_rcss_option(a)]
    args = _build_parser().parse_args(rest)
    if rcss_words and args.command not in TAKES_RCSS_OPTIONS:
        print(f"fakeserver {args.command}: rcssserver options only go with serve, run, sequence, acquire and experiment", file=sys.stderr)
        return 2
    module = import_module(f"{__package__}.{SUBCOMMANDS[args.command]}")
    return module.main(args, rcss_words)


if __name__ == "__main__":
    sys.exit(main())
