"""Every name ``docs/architecture.md`` quotes is one the code has: each file or folder it
names exists, each class, function and constant is defined, each ``Class.member`` is a
member of that class, each dotted module path leads to what it names. Read from the source
with ``ast`` (nothing is imported)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = ("sequences", "fakeserver", "expert_adapters")
TREES = (*OURS, "tests", "bench", "docker")
#: names the page quotes that are not ours, and why
EXTERNAL = {
    "next_event": "h11's, the model the core follows",
    "send": "h11's, beside next_event",
    "ast": "the standard library's",
    "typing.Protocol": "the standard library's",
}
IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*(\(.*\))?$")


def definitions(root: Path = ROOT) -> tuple[set[str], dict[str, set[str]], dict[str, set[str]]]:
    """(every name defined anywhere, each class's members, each module's top-level names)."""
    names: set[str] = set()
    members: dict[str, set[str]] = {}
    modules: dict[str, set[str]] = {}
    for top in OURS:
        for path in (root / top).rglob("*.py"):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = {n for node in tree.body for n in _bound(node)}
            for node in ast.walk(tree):
                names.update(_bound(node))
                if isinstance(node, ast.ClassDef):
                    own = members.setdefault(node.name, set())
                    for item in node.body:
                        own.update(_bound(item))
    return names, members, modules


def _bound(node: ast.AST) -> list[str]:
    """The names a statement binds (a def, a class, an assignment, an annotated field)."""
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    if isinstance(node, ast.Assign):
        return [t.id for t in node.targets if isinstance(t, ast.Name)]
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return [node.target.id]
    return []


def quoted(text: str) -> list[str]:
    return re.findall(r"`([^`\n]+)`", text)


def unknown_names(page: Path, root: Path = ROOT) -> list[str]:
    """What the page quotes that names nothing in the code at ``root``."""
    names, members, modules = definitions(root)
    files = {p.name for top in TREES if (root / top).exists() for p in (root / top).rglob("*")}
    wrong = []
    for q in quoted(page.read_text(encoding="utf-8")):
        if "/" in q or re.search(r"\.(py|json|jsonl|md|toml)$", q):
            if " " in q:
                continue
            rel = q.rstrip("/")
            if not any((base / rel).exists() for base in (root, root / "fakeserver")) and Path(rel).name not in files:
                wrong.append(f"{q}: no such file or folder")
            continue
        if not IDENT.match(q) or q in EXTERNAL:
            continue
        name = q.split("(", 1)[0]
        parts = name.split(".")
        if parts[0] in OURS:  # a module path, then what it names
            for cut in range(len(parts), 0, -1):
                mod = ".".join(parts[:cut])
                if mod in modules:
                    rest = parts[cut:]
                    if rest and rest[0] not in modules[mod]:
                        wrong.append(f"{q}: {mod} has no {rest[0]}")
                    break
            else:
                wrong.append(f"{q}: no such module")
        elif len(parts) == 1:
            if name.isidentifier() and ("_" in name or not name.islower()) and name not in names:
                wrong.append(f"{q}: defined nowhere")
        elif parts[0] in members:
            if parts[1] not in members[parts[0]]:
                wrong.append(f"{q}: {parts[0]} has no {parts[1]}")
        else:
            wrong.append(f"{q}: no class {parts[0]}")
    return wrong


def test_every_name_the_architecture_page_quotes_exists():
    wrong = unknown_names(ROOT / "docs" / "architecture.md")
    assert not wrong, "\n".join(wrong)


def test_the_checker_finds_names_that_are_gone(tmp_path):
    """A small tree and a page quoting names in it and names not in it: the checker names
    exactly those not in it."""
    (tmp_path / "fakeserver" / "core").mkdir(parents=True)
    (tmp_path / "fakeserver" / "__init__.py").write_text("")
    (tmp_path / "fakeserver" / "core" / "__init__.py").write_text("")
    (tmp_path / "fakeserver" / "core" / "servercore.py").write_text(
        "LIMIT = 3\n\n\nclass ServerCore:\n    cycle: int = 0\n\n    def view(self):\n        pass\n"
    )
    page = tmp_path / "page.md"
    page.write_text(
        "`ServerCore.view` `ServerCore.cycle` `ServerCore.begin_cycle(k)` `LIMIT` `Gone`\n"
        "`core/servercore.py` `core/absent.py` `fakeserver.core.servercore.LIMIT`\n"
        "`fakeserver.core.servercore.missing` `(think)` `--hold` `idle` `next_event`\n"
    )
    assert unknown_names(page, tmp_path) == [
        "ServerCore.begin_cycle(k): ServerCore has no begin_cycle",
        "Gone: defined nowhere",
        "core/absent.py: no such file or folder",
        "fakeserver.core.servercore.missing: fakeserver.core.servercore has no missing",
    ]
