"""The layers of ``docs/architecture.md``: a module imports only its own layer and those
below it. Read from the source with ``ast`` (nothing is imported)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: each layer, lowest first, and the layers it may import (besides itself)
ALLOWED: dict[str, set[str]] = {
    "sequences": set(),  # the domain: no wire, no sockets
    "fakeserver.protocol": set(),  # the codec: bytes and events, nothing of the domain
    "fakeserver.bridge": {"sequences", "fakeserver.protocol"},
    "fakeserver.core": {"sequences", "fakeserver.protocol", "fakeserver.bridge"},
    "fakeserver.daemon": {
        "sequences",
        "fakeserver.protocol",
        "fakeserver.bridge",
        "fakeserver.core",
    },
    "expert_adapters": {"sequences", "fakeserver.protocol", "fakeserver.bridge"},
    "fakeserver.commands": {
        "sequences",
        "fakeserver.protocol",
        "fakeserver.bridge",
        "fakeserver.core",
        "fakeserver.daemon",
        "expert_adapters",
    },
}
OURS = ("sequences", "fakeserver", "expert_adapters")


def layer_of(module: str) -> str:
    """The layer a dotted module name is in (the top-level ``fakeserver`` package and its
    ``__main__`` are the command line's)."""
    for layer in sorted(ALLOWED, key=len, reverse=True):
        if module == layer or module.startswith(layer + "."):
            return layer
    assert module.split(".")[0] == "fakeserver", module
    return "fakeserver.commands"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of one of our packages in the file."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
    return [(line, m) for line, m in out if m.split(".")[0] in OURS]


def sources() -> list[Path]:
    return [p for top in OURS for p in sorted((ROOT / top).rglob("*.py"))]


def test_every_module_imports_only_its_layer_and_below():
    wrong = []
    for path in sources():
        own = layer_of(module_name(path))
        for line, target in imports_of(path):
            other = layer_of(target)
            if other != own and other not in ALLOWED[own]:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {own} imports {target} ({other})")
    assert not wrong, "\n".join(wrong)


def test_the_rule_sees_a_wrong_import(tmp_path):
    # the check itself: a domain module that imports the codec is caught
    assert layer_of("sequences.scene") == "sequences"
    assert layer_of("fakeserver.protocol.events") == "fakeserver.protocol"
    assert layer_of("fakeserver.__main__") == "fakeserver.commands"
    assert "fakeserver.protocol" not in ALLOWED["sequences"]
    assert "fakeserver.daemon" not in ALLOWED["expert_adapters"]
    assert "fakeserver.core" not in ALLOWED["fakeserver.bridge"]


def test_relative_imports_are_resolved():
    found = dict((m, line) for line, m in imports_of(ROOT / "fakeserver" / "core" / "servercore.py"))
    assert "fakeserver.core.feeding" in found and "fakeserver.protocol" in found
    assert "fakeserver.bridge.actions" in found
