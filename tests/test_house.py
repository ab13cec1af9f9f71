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


ROOMS = {
    "cli": {"commands", "runtime", "errors", "progress"},
    "commands": {"experiment", "io", "report", "runtime", "errors", "progress"},
    "experiment": {"io", "report", "runtime", "errors", "progress"},
    "io": {"errors"},
    "report": {"io", "errors"},
}
"""What each room of the application may import beside itself and the three layers below it:
cli -> commands -> experiment -> {io, report}. ``io`` reads the configuration's types from the
experiment's non-stage modules (``lift_config``, ``demonstration``), nothing that runs a stage."""


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ROOMS else None


def test_the_application_rooms_import_downward():
    modules = package_modules()
    allowed_experiment = {"npimitate.experiment.lift_config", "npimitate.experiment.demonstration",
                          "npimitate.experiment"}  # fmt: skip
    crossings = []
    for name, path in modules.items():
        room = _room(name)
        if room is None:
            continue
        for imported in imports_of(path, name, set(modules)):
            target = _room(imported) or imported.split(".")[1] if "." in imported else None
            if _layer(imported) != "app" or target in (room, None) or target in ROOMS[room]:
                continue
            if room == "io" and imported in allowed_experiment:
                continue
            crossings.append(f"{name} imports {imported}")
    assert not crossings, "; ".join(crossings)


def test_no_stage_imports_another_stage():
    modules = package_modules()
    stages = {m for m in modules if m.startswith("npimitate.experiment.stages.")}
    assert len(stages) >= 12
    crossings = [
        f"{name} imports {imported}"
        for name in stages
        for imported in imports_of(modules[name], name, set(modules))
        if imported in stages or imported == "npimitate.experiment.lift_result"
    ]
    assert not crossings, "; ".join(crossings)
    readers = [name for name in stages if "LiftExperimentConfig" in modules[name].read_text()]
    assert not readers, f"stages that read the whole configuration: {readers}"


def test_run_lift_calls_the_stages_in_their_documented_order():
    """The order of ``npimitate.experiment.stages``' docstring is the order ``run_lift`` calls
    them in."""
    stages_doc = (REPO / "npimitate/experiment/stages/__init__.py").read_text()
    order = re.search(r"\n\n(teacher ->[^\n]+\n[^\n]*)\n", stages_doc).group(1).split("->")
    order = [word.strip() for word in order]
    tree = ast.parse((REPO / "npimitate/experiment/lift_result.py").read_text())
    run_lift = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "run_lift")
    calls = sorted(
        (node.lineno, node.func.id.removesuffix("_stage"))
        for node in ast.walk(run_lift)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        and node.func.id.endswith("_stage")
    )  # fmt: skip
    called = [name for _, name in calls]
    called = sorted(set(called), key=called.index)
    assert called == order
