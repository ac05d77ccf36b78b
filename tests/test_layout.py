"""The package layout: one subpackage per algorithm, and no import circle between the package's modules."""

import ast
from pathlib import Path

import sb3_bdqn

PACKAGE_DIR = Path(sb3_bdqn.__file__).parent


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Explicit imports of ``sb3_bdqn`` modules by each module (anywhere in it, ``TYPE_CHECKING`` blocks included)."""
    modules = {module_name(path): path for path in PACKAGE_DIR.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
            graph[name].update(target for target in targets if target in modules and target != name)
    return graph


def test_import_graph_has_no_circle() -> None:
    graph = import_graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for successor in sorted(graph[node]):
            assert state.get(successor) != 1, "import circle: " + " -> ".join([*path, node, successor])
            if successor not in state:
                visit(successor, [*path, node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    # The check sees the imports it should: the algorithm modules use the shared BLR maths.
    assert "sb3_bdqn.common.blr" in graph["sb3_bdqn.bdqn.bdqn"]
    assert "sb3_bdqn.common.blr" in graph["sb3_bdqn.su.su"]


def test_one_subpackage_per_algorithm() -> None:
    from sb3_bdqn.bdqn import BDQN, BDQNPolicy
    from sb3_bdqn.ddqn import DDQN
    from sb3_bdqn.su import SU, SUPolicy

    assert (sb3_bdqn.BDQN, sb3_bdqn.SU, sb3_bdqn.DDQN) == (BDQN, SU, DDQN)
    assert BDQN.policy_aliases["MlpPolicy"] is BDQNPolicy
    assert SU.policy_aliases["MlpPolicy"] is SUPolicy
    # No algorithm module imports another algorithm's module (each reads on its own, sharing sb3_bdqn.common)
    graph = import_graph()
    for algo, others in (("bdqn", ("su", "ddqn")), ("su", ("bdqn", "ddqn")), ("ddqn", ("bdqn", "su"))):
        for name in (name for name in graph if name.startswith(f"sb3_bdqn.{algo}")):
            for other in others:
                assert not any(target.startswith(f"sb3_bdqn.{other}") for target in graph[name]), (name, other)
