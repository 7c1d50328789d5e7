"""The package's shape: no import circle anywhere, lower layers never import higher ones, every sub-package says
what it holds, and no more than 12 modules sit directly in ``qbot_lab/``."""

from __future__ import annotations

import ast
from pathlib import Path

import qbot_lab

PACKAGE = Path(qbot_lab.__file__).resolve().parent

#: Layers, lowest first: a module may import its own layer and those below, never one above.
LAYERS = {"core": 0, "sim": 1, "cav": 1, "data": 2, "recordings": 2, "loop": 3, "diagnosis": 4, "study": 5, "viz": 6,
          "cli": 7, "__main__": 8}


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(("qbot_lab",) + parts)] = path
    return found


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every qbot_lab module ``name`` imports, at module level or inside functions (``from pkg import sub`` counts
    as importing ``pkg.sub`` where that is a module). Imports under ``if TYPE_CHECKING:`` never run and are for
    annotations only: they are left out."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and getattr(block.test, "id", None) == "TYPE_CHECKING" for n in ast.walk(block)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            subs = {f"{target}.{alias.name}" for alias in node.names} & set(modules)
            found |= subs or {target}
    return {m for m in found if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _group(module: str) -> str:
    """The sub-package (or ``__main__``) a module belongs to; ``core`` for the top-level modules."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "core"


def _layer(module: str) -> int:
    return LAYERS[_group(module)]


def test_the_walker_sees_imports_inside_functions():
    graph = _graph()
    assert "qbot_lab.study.reproduce" in graph["qbot_lab.cli.study"], "imported inside a handler"
    assert "qbot_lab.sim.faults.motor" in graph["qbot_lab.sim.faults"]


def test_no_import_circle():
    graph = _graph()
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)


def test_lower_layers_never_import_higher_ones():
    bad = [f"{a} imports {b}" for a, targets in _graph().items() for b in sorted(targets) if _layer(b) > _layer(a)]
    assert not bad, "; ".join(bad)
    sim_cav = [f"{a} imports {b}" for a, targets in _graph().items() for b in targets
               if {_group(a), _group(b)} == {"sim", "cav"}]
    assert not sim_cav, "the two simulators stay independent: " + "; ".join(sim_cav)


def test_every_sub_package_says_what_it_holds_and_the_top_stays_small():
    for init in PACKAGE.rglob("__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
        assert doc and len(doc) > 60, f"{init} has no docstring saying what the package holds"
    top = [p.name for p in PACKAGE.glob("*.py")]
    assert len(top) <= 12, f"{len(top)} modules directly in qbot_lab/: {sorted(top)}"


def test_viz_takes_from_study_only_what_the_package_exports():
    graph = _graph()
    reaching = [f"{a} imports {b}" for a, targets in graph.items() if _group(a) == "viz" for b in sorted(targets)
                if _group(b) == "study" and b != "qbot_lab.study"]
    assert not reaching, "; ".join(reaching)
    assert "qbot_lab.study" in graph["qbot_lab.viz.loop_video"]


def test_library_code_never_imports_through_the_facade():
    """``qbot_lab/__init__.py`` re-exports names lazily for users; the package's own modules import each name from
    the module that defines it, so the layers above stay visible to the other rules."""
    exported = set(qbot_lab._EXPORTS)
    through = []
    for name, path in _modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "qbot_lab" and not node.level:
                through += [f"{name}: {a.name}" for a in node.names if a.name in exported]
    assert not through, "; ".join(through)
    for public, module in qbot_lab._EXPORTS.items():
        assert module in _modules(), f"{public} points at {module}, which is no module of the package"


def test_one_file_a_fault_class_in_both_simulators():
    from qbot_lab.cav.faults import fault_names as cav_faults
    from qbot_lab.sim.faults import fault_names as qbot_faults

    for folder, names in (("sim/faults", qbot_faults()), ("cav/faults", cav_faults())):
        files = {p.stem for p in (PACKAGE / folder).glob("*.py")} - {"__init__", "base"}
        assert len(files) == len(names), (folder, sorted(files), names)
