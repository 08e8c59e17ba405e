"""rcssserver-style options: ``server::port=6000``, ``player::player_types=7``, ``.conf`` files.

So that a script that starts rcssserver can start ``fakeserver serve`` with the same words:
``server::NAME=VALUE`` and ``player::NAME=VALUE`` set parameters (with rcssserver's value forms:
``true/false/on/off/1/0`` for booleans, quoted or bare strings), ``include=FILE`` reads a
configuration file, and options of modules the fake server has no use for (``CSVSaver::``) are
accepted and reported as ignored. A configuration file has one option a line, as
``server::port = 6000``, ``server::port : 6000`` or ``port = 6000`` under its module's file name
(``server.conf``, ``player.conf``), with ``#`` and ``//`` comments.

Every mistake raises :class:`OptionError` naming the option (and the file and line).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import attrs

from ..protocol.errors import LocalProtocolError
from ..protocol.params import PLAYER_PARAM_SPECS, SERVER_PARAM_SPECS, PlayerParams, ServerParams

__all__ = ["OptionError", "RcssOptions", "parse_rcss_options", "is_rcss_option"]

_IGNORED_MODULES = ("CSVSaver",)


class OptionError(ValueError):
    """A bad rcssserver-style option; the message names what and where."""


@attrs.frozen
class RcssOptions:
    server: ServerParams
    player: PlayerParams
    ignored: tuple[str, ...] = ()
    #: the options given (``server::NAME``, ``player::NAME``), in order: the rest are defaults
    given: tuple[str, ...] = ()

    def given_values(self) -> dict[str, dict[str, object]]:
        """What was given, by module: ``{"server": {name: value}, "player": {...}}``."""
        out: dict[str, dict[str, object]] = {"server": {}, "player": {}}
        for key in self.given:
            module, name = key.split("::", 1)
            params = self.server if module == "server" else self.player
            out[module][name] = params[name]
        return out


def is_rcss_option(arg: str) -> bool:
    """Whether a command-line word is an rcssserver-style option (``[-[-]]ns::name=value`` or
    ``include=file``)."""
    word = arg.lstrip("-")
    return "::" in word.split("=", 1)[0] or word.startswith("include=")


def _split(word: str, where: str) -> tuple[str, str, str]:
    word = word.strip().lstrip("-")
    if "=" not in word:
        raise OptionError(f"{where}: expected NAMESPACE::NAME=VALUE, got {word!r}")
    key, value = word.split("=", 1)
    key = key.strip()
    value = value.strip()
    if "::" in key:
        module, name = key.split("::", 1)
    else:
        module, name = "", key
    if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
        value = value[1:-1]
    return module, name, value


def parse_rcss_options(
    words: Iterable[str], server: ServerParams | None = None, player: PlayerParams | None = None
) -> RcssOptions:
    """Apply rcssserver-style ``words`` (command-line options, in order) to the defaults."""
    server_values: dict[str, object] = {}
    player_values: dict[str, object] = {}
    ignored: list[str] = []
    given: dict[str, None] = {}

    def apply(module: str, name: str, value: str, where: str, default_module: str) -> None:
        module = module or default_module
        if module in ("server", "player"):
            given[f"{module}::{name}"] = None
        if module == "server":
            if name not in SERVER_PARAM_SPECS:
                raise OptionError(f"{where}: unknown option server::{name}")
            server_values[name] = value
        elif module == "player":
            if name not in PLAYER_PARAM_SPECS:
                raise OptionError(f"{where}: unknown option player::{name}")
            player_values[name] = value
        elif module in _IGNORED_MODULES:
            ignored.append(f"{module}::{name}")
        else:
            raise OptionError(f"{where}: unknown module {module!r} in {module}::{name}")

    def read_file(path: Path, depth: int) -> None:
        if depth > 8:
            raise OptionError(f"{path}: include nesting too deep")
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise OptionError(f"{path}: cannot read: {exc.strerror}") from None
        default_module = path.stem if path.stem in ("server", "player") else ""
        for lineno, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0]
            if "//" in line:
                line = line.split("//", 1)[0]
            line = line.strip()
            if not line:
                continue
            where = f"{path}:{lineno}"
            if line.startswith("include"):
                rest = line[len("include") :].strip().lstrip("=").strip().strip("'\"")
                read_file((path.parent / rest).resolve(), depth + 1)
                continue
            if "=" not in line and ":" in line.replace("::", ""):
                head, _, tail = line.rpartition(":")
                line = f"{head.strip()}={tail.strip()}"
            module, name, value = _split(line, where)
            if not module and not default_module:
                raise OptionError(f"{where}: option {name!r} needs a module (server:: or player::)")
            apply(module, name, value, where, default_module)

    for i, word in enumerate(words):
        where = f"option {i + 1} ({word!r})"
        bare = word.lstrip("-")
        if bare.startswith("include="):
            read_file(Path(bare.split("=", 1)[1].strip("'\"")), 0)
            continue
        module, name, value = _split(bare, where)
        if not module:
            raise OptionError(f"{where}: expected NAMESPACE::NAME=VALUE")
        apply(module, name, value, where, "")

    try:
        server_params = ServerParams.from_mapping(server_values, base=server)
        player_params = PlayerParams.from_mapping(player_values, base=player)
    except LocalProtocolError as exc:
        raise OptionError(str(exc)) from None
    return RcssOptions(server_params, player_params, tuple(ignored), tuple(given))
