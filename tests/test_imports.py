"""The import graph of windplan: no cycle, and no stage importing a later one (lazy imports included);
only the task layer touches Hydra, and a ``bench/`` script reaches the task layer only through its face.

The graph is read from the source (every ``import``, also those inside functions), so an
optional dependency that is not installed cannot hide an edge.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
BENCH = Path(__file__).resolve().parents[1] / "bench"
#: The pipeline order; modules directly under windplan (conventions, errors, io, ...) come first.
STAGES = ("geometry", "cfd", "data", "model", "challenge", "planning", "flight", "study", "tasks")
#: What a bench script may take from the task layer: its face (``windplan.tasks.compose``) and a task's ``run``,
#: as a root script does. Anything else there is the task layer's own business.
TASK_FACE = {"windplan.tasks": {"compose"}}


def module_names(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package under ``root``."""
    names = {}
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = f
    return names


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its source (``from a import b``: ``a.b`` if a module)."""
    modules = module_names(root)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            for target in targets:
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]``, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for root in sorted(graph):
        if root in state:
            continue
        path, todo = [root], [iter(sorted(graph[root]))]
        state[root] = 1
        while todo:
            nxt = next(todo[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                todo.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                todo.append(iter(sorted(graph[nxt])))
    return None


def stage_rank(module: str) -> int:
    """0 for the shared modules directly under windplan, then 1, 2, ... in pipeline order."""
    parts = module.split(".")
    return STAGES.index(parts[1]) + 1 if len(parts) > 2 or (len(parts) == 2 and parts[1] in STAGES) else 0


def test_windplan_has_no_import_cycle():
    graph = import_graph(SRC / "windplan")
    assert len(graph) > 50 and "windplan.cfd.solver" in graph["windplan.cfd.engines"]
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


def test_no_stage_imports_a_later_stage():
    graph = import_graph(SRC / "windplan")
    backwards = sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets if stage_rank(b) > stage_rank(a))
    assert backwards == []


def test_the_checks_see_a_cycle_and_a_backward_import(tmp_path):
    pkg = tmp_path / "windplan"
    for d in ("geometry", "cfd"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "cfd" / "solver.py").write_text("def make():\n    from windplan.cfd.engine import Engine\n")
    (pkg / "cfd" / "engine.py").write_text("from windplan.cfd import solver\n")
    (pkg / "geometry" / "scene.py").write_text("from . import sdf\n")
    (pkg / "geometry" / "sdf.py").write_text("import windplan.cfd.solver\n")
    graph = import_graph(pkg)
    assert graph["windplan.geometry.scene"] == {"windplan.geometry.sdf"}
    assert find_cycle(graph) in (["windplan.cfd.engine", "windplan.cfd.solver", "windplan.cfd.engine"],
                                 ["windplan.cfd.solver", "windplan.cfd.engine", "windplan.cfd.solver"])
    assert stage_rank("windplan.geometry.sdf") < stage_rank("windplan.cfd.solver")
    assert stage_rank("windplan.conventions") == 0 and stage_rank("windplan.tasks") == len(STAGES)



def imported_names(path: Path) -> list[tuple[str, str | None]]:
    """``(module, name)`` for every import in ``path`` (``name`` None for ``import module``)."""
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out += [(node.module, alias.name) for alias in node.names]
    return out


def task_layer_misuse(path: Path) -> list[str]:
    """The imports of a script that reach past the task layer's face, or into Hydra itself."""
    bad = []
    for module, name in imported_names(path):
        if module.split(".")[0] in ("hydra", "omegaconf"):
            bad.append(f"{path.name}: {module}" + (f".{name}" if name else ""))
        elif module == "windplan.tasks" or module.startswith("windplan.tasks."):
            allowed = name == "run" and module != "windplan.tasks" or name in TASK_FACE.get(module, set())
            if not allowed:
                bad.append(f"{path.name}: {module}" + (f".{name}" if name else ""))
    return bad


def test_only_the_task_layer_touches_hydra():
    graph = import_graph(SRC / "windplan")
    stages = [m for m in graph if stage_rank(m) < len(STAGES)]
    assert len(stages) > 50
    found = [f"{m}: {module}" for m in stages for module, _ in imported_names(module_names(SRC / "windplan")[m])
             if module.split(".")[0] in ("hydra", "omegaconf")]
    assert found == []


def test_bench_scripts_reach_the_task_layer_only_through_its_face():
    scripts = sorted(BENCH.glob("*.py"))
    assert len(scripts) >= 9
    assert [bad for script in scripts for bad in task_layer_misuse(script)] == []


def test_the_face_check_sees_a_task_internal_and_a_hydra_compose(tmp_path):
    script = tmp_path / "bench.py"
    script.write_text("from windplan.tasks.plan import run, challenge_spec\nfrom windplan.tasks import compose\n"
                      "def f():\n    from hydra import compose, initialize_config_dir\n    import windplan.tasks.fly\n")
    assert task_layer_misuse(script) == ["bench.py: windplan.tasks.plan.challenge_spec", "bench.py: hydra.compose",
                                         "bench.py: hydra.initialize_config_dir", "bench.py: windplan.tasks.fly"]
    graph = {"windplan.study.runner": {"windplan.tasks.plan"}, "windplan.tasks.study": {"windplan.study.runner"}}
    assert [f"{a} -> {b}" for a, t in graph.items() for b in t if stage_rank(b) > stage_rank(a)] == [
        "windplan.study.runner -> windplan.tasks.plan"]  # a library stage importing the task layer is backwards
