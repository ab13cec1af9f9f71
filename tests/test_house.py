"""The house rules that a reader of the code relies on: the package imports only downward (no
circle, function-local imports included), and no text of the project tells its own history."""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = {"npimitate": REPO / "npimitate", "npimitate.models": REPO / "models",
                "npimitate.inference": REPO / "inference",
                "npimitate.sim": REPO / "sim"}  # fmt: skip


def package_modules() -> dict[str, Path]:
    modules = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in folder.rglob("*.py"):
            if package == "npimitate" and path.parent.name in ("models", "inference", "sim"):
                continue
            parts = path.relative_to(folder).with_suffix("").parts
            name = ".".join((package, *parts))
            modules[name.removesuffix(".__init__")] = path
    return modules


def imports_of(path: Path, name: str, modules: set[str]) -> set[str]:
    """Package modules ``path`` imports anywhere in it (a package import counts as its
    ``__init__``; ``from package import module`` as the module)."""
    found = set()
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))  # fmt: skip
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in found if m in modules and m != name}


def test_the_package_imports_form_no_circle():
    modules = package_modules()
    graph = {name: imports_of(path, name, set(modules)) for name, path in modules.items()}
    for name in graph:  # a module's package __init__ is not an edge back to it
        graph[name] = {m for m in graph[name] if not name.startswith(m + ".")}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles[:5])


# The phrases are spelt with character classes so that this file does not match itself.
HISTORY = re.compile(
    r"\bsession[s]? \d+|\bissue[s]? #?\d+|#\d{1,3}\b(?![0-9a-fA-F])|lab[ ]notebook"
    r"|kept[ ]for the record|\bbefore (it|this|that) changed\b|\bnot[ ]adopted\b",
    re.I,
)


def tracked_text_files() -> list[Path]:
    try:
        listed = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                                check=True).stdout.split()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    suffixes = {".py", ".md", ".toml", ".ipynb", ".xml", ".txt", ".cfg", ".yml", ".yaml", ""}
    return [REPO / f for f in listed if Path(f).suffix in suffixes and (REPO / f).is_file()]


def test_no_text_of_the_project_tells_its_development_history():
    hits = []
    for path in tracked_text_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), start=1):
            if HISTORY.search(line):
                hits.append(f"{path.relative_to(REPO)}:{number}: {line.strip()[:80]}")
    assert not hits, "\n".join(hits[:20])


def test_the_biggest_module_stays_readable():
    sizes = {name: len(path.read_text().splitlines()) for name, path in package_modules().items()}
    largest = max(sizes, key=sizes.get)
    assert sizes[largest] <= 400, f"{largest}: {sizes[largest]} lines"


LAYERS = {"models": {"models"}, "inference": {"inference", "models"}, "sim": {"sim"},
          "app": {"app", "models", "inference", "sim"}}  # fmt: skip
"""What each layer may import: the models are the leaves; inference runs them and knows no
simulator (it drives the robot through ``inference.environment.LiftEnvironment``); the simulator
knows no model; the application joins them."""


def _layer(module: str) -> str:
    for layer in ("models", "inference", "sim"):
        if module == f"npimitate.{layer}" or module.startswith(f"npimitate.{layer}."):
            return layer
    return "app"


def test_the_layers_import_downward():
    modules = package_modules()
    crossings = [
        f"{name} imports {imported}"
        for name, path in modules.items()
        for imported in imports_of(path, name, set(modules))
        if _layer(imported) not in LAYERS[_layer(name)]
    ]
    assert not crossings, "; ".join(crossings)
