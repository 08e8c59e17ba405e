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


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of one of our packages in the file."""
    name = module_name(path, root)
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


def sources(root: Path = ROOT) -> list[Path]:
    return [p for top in OURS for p in sorted((root / top).rglob("*.py"))]


def wrong_imports(root: Path = ROOT) -> list[str]:
    """Every import in the tree at ``root`` that goes up or sideways, as ``file:line: ...``."""
    wrong = []
    for path in sources(root):
        own = layer_of(module_name(path, root))
        for line, target in imports_of(path, root):
            other = layer_of(target)
            if other != own and other not in ALLOWED[own]:
                wrong.append(f"{path.relative_to(root)}:{line}: {own} imports {target} ({other})")
    return wrong


def test_every_module_imports_only_its_layer_and_below():
    wrong = wrong_imports()
    assert not wrong, "\n".join(wrong)


def test_the_checker_finds_planted_wrong_imports(tmp_path):
    """The checker run on a small tree with wrong imports planted in it (the domain importing
    the codec, the core the daemon by a relative import, an adapter the daemon inside a
    function) and right ones beside them: it names exactly the wrong ones."""
    files = {
        "sequences/__init__.py": "",
        "sequences/scene.py": "import math\nfrom sequences.field import x\nfrom fakeserver.protocol import See\n",
        "fakeserver/__init__.py": "",
        "fakeserver/core/__init__.py": "",
        "fakeserver/core/cycle.py": "from ..bridge import render\nfrom ..daemon.udp import UdpSocket\n",
        "expert_adapters/__init__.py": "",
        "expert_adapters/stub.py": "from fakeserver.protocol import Init\n\n\ndef f():\n    from fakeserver.daemon import control\n",
        "fakeserver/commands/run.py": "from ..daemon.control import ControlClient\nfrom expert_adapters import stub\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert sorted(wrong_imports(tmp_path)) == [
        "expert_adapters/stub.py:5: expert_adapters imports fakeserver.daemon (fakeserver.daemon)",
        "fakeserver/core/cycle.py:2: fakeserver.core imports fakeserver.daemon.udp (fakeserver.daemon)",
        "sequences/scene.py:3: sequences imports fakeserver.protocol (fakeserver.protocol)",
    ]


def test_relative_imports_are_resolved():
    found = dict((m, line) for line, m in imports_of(ROOT / "fakeserver" / "core" / "servercore.py"))
    assert "fakeserver.core.feeding" in found and "fakeserver.protocol" in found
    assert "fakeserver.bridge.actions" in found
