"""The package's shape: no import circle, the ROS layer on core's public names, small modules."""

import ast
from pathlib import Path

import orientation_estimator.core as core
from conftest import REPO

PKG = REPO / 'orientation_estimator'
MAX_LINES = 500


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PKG.rglob('*.py')):
        parts = list(f.relative_to(REPO).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts.pop()
        out['.'.join(parts)] = f
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == 'TYPE_CHECKING') or (
        isinstance(t, ast.Attribute) and t.attr == 'TYPE_CHECKING')


def _imports(name: str, path: Path) -> list[tuple[str, list[str]]]:
    """Return ``(imported module, names)`` for every import in the module, lazy ones too.

    Imports under ``if TYPE_CHECKING:`` are left out (they never run).
    """
    package = name if path.name == '__init__.py' else name.rsplit('.', 1)[0]
    found = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, ast.Import):
                found.extend((a.name, []) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = package.split('.')
                if child.level:
                    base = base[:len(base) - child.level + 1]
                    mod = '.'.join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ''
                found.append((mod, [a.name for a in child.names]))
            visit(child)

    visit(ast.parse(path.read_text()))
    return found


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for name, path in MODULES.items():
        for mod, names in _imports(name, path):
            targets = [f'{mod}.{n}' for n in names if f'{mod}.{n}' in MODULES]
            if len(targets) < max(1, len(names)) and mod in MODULES:
                targets.append(mod)                 # names defined in (or through) mod
            graph[name].update(t for t in targets if t != name)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Return the strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_the_graph_sees_the_imports():
    g = _graph()
    assert ('orientation_estimator.core.filter'
            in g['orientation_estimator.core.models.orientation'])
    assert 'orientation_estimator.core.rotation' in g['orientation_estimator.eval.metrics']
    assert 'orientation_estimator.core' in g['orientation_estimator.ros.pipeline']
    # a circle made on purpose is found
    g['orientation_estimator.core.rotation'].add('orientation_estimator.core.models.orientation')
    assert _cycles(g)


def test_no_import_circle():
    assert _cycles(_graph()) == []


def test_ros_layer_uses_only_the_cores_public_names():
    public = set(core.__all__)
    bad = []
    for name, path in MODULES.items():
        if not name.startswith('orientation_estimator.ros'):
            continue
        for mod, names in _imports(name, path):
            if mod.startswith('orientation_estimator.core.'):
                bad.append(f'{name}: imports {mod}')
            elif mod == 'orientation_estimator.core':
                bad += [f'{name}: imports core.{n}' for n in names if n not in public]
    assert bad == []


def test_no_module_over_500_lines():
    long = {n: len(p.read_text().splitlines()) for n, p in MODULES.items()}
    assert {n: k for n, k in long.items() if k > MAX_LINES} == {}
