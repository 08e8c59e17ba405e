"""The layers of ``docs/architecture.md``: a module imports only its own layer and those
below it; the domain's subpackages likewise among themselves; no module imports inside a
function (where an import circle would hide); and no import circle between modules. Read
from the source with ``ast`` (nothing is imported)."""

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
#: the domain's subpackages, lowest first: each imports only itself and those before it
DOMAIN = (
    "sequences.cases",
    "sequences.store",
    "sequences.connecting",
    "sequences.experiments",
    "sequences.active",
)
#: the library layers, where an import inside a function is not allowed
LIBRARY = ("sequences", "fakeserver.core", "fakeserver.daemon", "fakeserver.protocol", "fakeserver.bridge")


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


def _targets(node: ast.Import | ast.ImportFrom, package: str) -> list[str]:
    """The absolute module (or, for ``from package import module``, the modules) an import
    names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:
        base = package.split(".")
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    return [target] + [f"{target}.{a.name}" for a in node.names]


def _import_nodes(path: Path, root: Path):
    """(node, absolute targets, inside a function) of every import of ours in the file."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    inner = {
        id(n)
        for f in ast.walk(tree)
        if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for n in ast.walk(f)
    }
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            targets = [m for m in _targets(node, package) if m.split(".")[0] in OURS]
            if targets:
                yield node, targets, id(node) in inner


def imports_of(path: Path, root: Path = ROOT) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of one of our packages in the file (for
    ``from p import name``, the module ``p``)."""
    return [(node.lineno, targets[0]) for node, targets, _ in _import_nodes(path, root)]


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (``from p import m`` counts as importing the
    module ``p.m`` where there is one, else ``p``)."""
    paths = {module_name(p, root): p for p in sources(root)}
    graph: dict[str, set[str]] = {m: set() for m in paths}
    for m, path in paths.items():
        for _, targets, _ in _import_nodes(path, root):
            subs = [t for t in targets[1:] if t in paths]
            for t in subs or targets[:1]:
                if t in paths and t != m:
                    graph[m].add(t)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of a module graph: its strongly connected components of more than
    one module (Tarjan's algorithm, without recursion)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            v, nexts = work[-1]
            for w in nexts:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    scc = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        scc.append(w)
                        if w == v:
                            break
                    if len(scc) > 1:
                        found.append(sorted(scc))
    return found


def imports_in_functions(root: Path = ROOT) -> list[str]:
    """Every import of ours inside a function of a library layer, as ``file:line: module``."""
    out = []
    for path in sources(root):
        name = module_name(path, root)
        if not any(name == lib or name.startswith(lib + ".") for lib in LIBRARY):
            continue
        for node, targets, inner in _import_nodes(path, root):
            if inner:
                out.append(f"{path.relative_to(root)}:{node.lineno}: {targets[0]}")
    return out


def domain_of(module: str) -> int | None:
    for k, sub in enumerate(DOMAIN):
        if module == sub or module.startswith(sub + "."):
            return k
    return None


def wrong_domain_imports(root: Path = ROOT) -> list[str]:
    """Every import in the domain that goes to a subpackage above the importer's."""
    wrong = []
    for path in sources(root):
        own = domain_of(module_name(path, root))
        if own is None:
            continue
        for line, target in imports_of(path, root):
            other = domain_of(target)
            if other is not None and other > own:
                wrong.append(f"{path.relative_to(root)}:{line}: {DOMAIN[own]} imports {target}")
    return wrong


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
        "sequences/cases/scene.py": "import math\nfrom sequences.cases.field import x\nfrom fakeserver.protocol import See\n",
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
        "sequences/cases/scene.py:3: sequences imports fakeserver.protocol (fakeserver.protocol)",
    ]


def test_relative_imports_are_resolved():
    found = dict((m, line) for line, m in imports_of(ROOT / "fakeserver" / "core" / "servercore.py"))
    assert "fakeserver.core.feeding" in found and "fakeserver.protocol" in found
    assert "fakeserver.bridge.actions" in found


def test_the_domain_subpackages_import_only_those_below():
    wrong = wrong_domain_imports()
    assert not wrong, "\n".join(wrong)


def test_every_domain_module_is_in_a_subpackage():
    loose = [
        module_name(p)
        for p in sorted((ROOT / "sequences").rglob("*.py"))
        if module_name(p) != "sequences" and domain_of(module_name(p)) is None
    ]
    assert loose == []


def test_no_library_module_imports_inside_a_function():
    found = imports_in_functions()
    assert not found, "\n".join(found)


def test_no_import_circle_between_modules():
    assert circles(module_graph()) == []


def test_the_checkers_find_planted_circles_and_hidden_imports(tmp_path):
    """A small tree with a circle of three modules (one leg of it hidden in a function, one
    through ``from package import module``), a domain import going up, and right imports
    beside them: each checker names exactly what was planted."""
    files = {
        "sequences/__init__.py": "",
        "sequences/cases/__init__.py": "",
        "sequences/cases/a.py": "from . import b\n",
        "sequences/cases/b.py": "import math\n\n\ndef f():\n    from .c import x\n",
        "sequences/cases/c.py": "from sequences.cases.a import y\nfrom ..store.s import z\n",
        "sequences/store/__init__.py": "",
        "sequences/store/s.py": "import math\n",
        "fakeserver/__init__.py": "",
        "fakeserver/commands/__init__.py": "",
        "fakeserver/commands/run.py": "def main():\n    from sequences.cases import a\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert circles(module_graph(tmp_path)) == [
        ["sequences.cases.a", "sequences.cases.b", "sequences.cases.c"],
    ]
    # the command line may import lazily; the library may not
    assert imports_in_functions(tmp_path) == ["sequences/cases/b.py:5: sequences.cases.c"]
    assert wrong_domain_imports(tmp_path) == [
        "sequences/cases/c.py:2: sequences.cases imports sequences.store.s"
    ]


def core_fields_read(root: Path = ROOT) -> list[str]:
    """Every place in the daemon (the shell) that reads or writes an attribute of the core
    other than calling its method: ``core.X`` or ``<anything>.core.X`` not called."""
    out = []
    for path in sorted((root / "fakeserver" / "daemon").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
        for n in ast.walk(tree):
            if not isinstance(n, ast.Attribute) or id(n) in called:
                continue
            v = n.value
            if (isinstance(v, ast.Name) and v.id == "core") or (isinstance(v, ast.Attribute) and v.attr == "core"):
                out.append((str(path.relative_to(root)), n.lineno, f"core.{n.attr}"))
    return [f"{f}:{line}: {what}" for f, line, what in sorted(out)]


def test_the_shell_reads_no_field_of_the_core():
    found = core_fields_read()
    assert not found, "\n".join(found)


def test_the_field_checker_finds_planted_reads(tmp_path):
    (tmp_path / "fakeserver" / "daemon").mkdir(parents=True)
    (tmp_path / "fakeserver" / "daemon" / "x.py").write_text(
        "def f(server, core):\n"
        "    core.view()\n"
        "    server.core.status('all')\n"
        "    n = len(server.core.live)\n"
        "    core.queue.retire(3)\n"
        "    core.cycle = 4\n"
    )
    assert core_fields_read(tmp_path) == [
        "fakeserver/daemon/x.py:4: core.live",
        "fakeserver/daemon/x.py:5: core.queue",
        "fakeserver/daemon/x.py:6: core.cycle",
    ]


#: a client's parts and the one module that may write each (fakeserver/core/client.py)
PART_OWNERS = {"showing": "presentation", "progress": "sequencing", "pace": "servercore"}
_MUTATORS = {"append", "extend", "clear", "pop", "popleft", "appendleft", "update", "remove", "insert", "add", "discard"}


def client_part_writes(root: Path = ROOT) -> list[str]:
    """Every place outside its owner module that writes a part of a client (an assignment
    to ``x.showing.y``, a mutating call on ``x.progress.y``, or an alias ``p = x.pace`` to
    write through)."""
    out = []
    for path in sorted((root / "fakeserver").rglob("*.py")):
        module = path.stem
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))

        def part(node) -> str | None:
            if isinstance(node, ast.Attribute) and node.attr in PART_OWNERS:
                return node.attr
            return None

        for n in ast.walk(tree):
            found = None
            if isinstance(n, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
                targets = n.targets if isinstance(n, ast.Assign) else [n.target]
                flat = [e for t in targets for e in (t.elts if isinstance(t, ast.Tuple) else [t])]
                for t in flat:
                    if isinstance(t, ast.Attribute) and part(t.value):
                        found = part(t.value)
                if isinstance(n, ast.Assign) and part(n.value):  # an alias to write through
                    found = found or part(n.value)
            elif isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr in _MUTATORS:
                inner = n.func.value
                if isinstance(inner, ast.Attribute) and part(inner.value):
                    found = part(inner.value)
            if found and PART_OWNERS[found] != module:
                out.append((str(path.relative_to(root)), n.lineno, found))
    return [f"{f}:{line}: writes a client's {what} (owned by {PART_OWNERS[what]}.py)" for f, line, what in sorted(out)]


def test_each_part_of_a_client_is_written_by_its_owner_only():
    found = client_part_writes()
    assert not found, "\n".join(found)


def test_the_owner_checker_finds_planted_writes(tmp_path):
    (tmp_path / "fakeserver" / "core").mkdir(parents=True)
    (tmp_path / "fakeserver" / "core" / "presentation.py").write_text(
        "def f(c):\n    c.showing.wire_time += 1\n    c.progress.feed = None\n"
    )
    (tmp_path / "fakeserver" / "core" / "audio.py").write_text(
        "def g(c):\n    c.showing.after_sense_body.extend([1])\n    p = c.pace\n    n = c.pace.cycle\n"
    )
    assert client_part_writes(tmp_path) == [
        "fakeserver/core/audio.py:2: writes a client's showing (owned by presentation.py)",
        "fakeserver/core/audio.py:3: writes a client's pace (owned by servercore.py)",
        "fakeserver/core/presentation.py:3: writes a client's progress (owned by sequencing.py)",
    ]
