"""The package's layers run one way: no module imports, directly or through others, a module that imports it back.

Every ``import`` of an ``sb3_dbc`` module counts, at the top of a file or inside a function (a deferred import hides a
cycle from Python's import machinery, not from a reader), and so does each module a package's ``_LAZY_EXPORTS``
table names (:mod:`sb3_dbc.common.lazy_exports`: imported at the first use of a name). An import of a package counts
as an import of its ``__init__``; ``from package import name`` counts as an import of the submodule ``name`` when
there is one.
"""

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_dbc"


def module_files() -> dict[str, Path]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _is_lazy_exports_table(node: ast.AST) -> bool:
    """``_LAZY_EXPORTS = {"sb3_dbc.<module>": (...), ...}``, with or without a type annotation."""
    if isinstance(node, ast.Assign):
        names = [target.id for target in node.targets if isinstance(target, ast.Name)]
    elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        names = [node.target.id]
    else:
        return False
    if "_LAZY_EXPORTS" not in names:
        return False
    keys = node.value.keys if isinstance(node.value, ast.Dict) else [None]
    assert all(isinstance(key, ast.Constant) and str(key.value).startswith("sb3_dbc") for key in keys), (
        "a _LAZY_EXPORTS table is a dict literal keyed by sb3_dbc module names (the layer check reads them)"
    )
    return True


def import_graph() -> dict[str, set[str]]:
    modules = module_files()

    def owner(name: str) -> str | None:
        while name not in modules:
            if "." not in name:
                return None
            name = name.rsplit(".", 1)[0]
        return name

    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str | None] = []
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("sb3_dbc"):
                for alias in node.names:
                    submodule = f"{node.module}.{alias.name}"
                    targets.append(submodule if submodule in modules else owner(node.module))
            elif isinstance(node, ast.Import):
                targets += [owner(alias.name) for alias in node.names if alias.name.startswith("sb3_dbc")]
            elif _is_lazy_exports_table(node):
                targets += [owner(key.value) for key in node.value.keys]
            graph[name] |= {target for target in targets if target and target != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_cycles():
    graph = import_graph()
    assert "sb3_dbc.objective_sac.objective_sac" in graph and graph["sb3_dbc.dbc.dbc"]
    assert {"sb3_dbc.dbc", "sb3_dbc.common.allocator"} <= graph["sb3_dbc"]  # lazy re-exports count as imports
    assert "sb3_dbc.envs.dmc" in graph["sb3_dbc.envs"] and "sb3_dbc.analysis.tsne" in graph["sb3_dbc.analysis"]
    found = cycles(graph)
    details = [{module: sorted(graph[module] & set(cycle)) for module in cycle} for cycle in found]
    assert not found, f"import cycles (module -> the cycle's modules it imports): {details}"


ARCHITECTURE = PACKAGE.parent / "docs" / "architecture.md"


def documented_layers() -> dict[str, int]:
    """``{module: layer number}`` from docs/architecture.md: each ``### <n>. <layer>`` heading, then the
    ``sb3_dbc/...py`` paths named in backticks in that section."""
    layers: dict[str, int] = {}
    layer = None
    for line in ARCHITECTURE.read_text().splitlines():
        heading = re.match(r"### (\d+)\. ", line)
        if heading:
            layer = int(heading.group(1))
        elif line.startswith("## "):
            layer = None
        elif layer is not None:
            for path in re.findall(r"`(sb3_dbc/[\w/]+\.py)`", line):
                parts = list(Path(path).with_suffix("").parts)
                module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
                assert module not in layers, f"{path} is listed twice in {ARCHITECTURE.name}"
                layers[module] = layer
    return layers


def _folder(module: str) -> str:
    return ".".join(module.split(".")[:2])


def upward_imports(graph: dict[str, set[str]], layers: dict[str, int]) -> list[str]:
    """The imports of a module from a layer above its own, or from another folder of its own layer."""
    return [
        f"{module} (layer {layers[module]}) imports {target} (layer {layers[target]})"
        for module, targets in sorted(graph.items())
        for target in sorted(targets)
        if layers[target] < layers[module] or (layers[target] == layers[module] and _folder(target) != _folder(module))
    ]


def test_the_layer_check_finds_upward_and_sideways_imports():
    layers = {"sb3_dbc.cli.a": 1, "sb3_dbc.envs.b": 2, "sb3_dbc.envs.c": 2, "sb3_dbc.common.d": 2}
    assert upward_imports({"sb3_dbc.cli.a": {"sb3_dbc.envs.b"}, "sb3_dbc.envs.b": {"sb3_dbc.envs.c"}}, layers) == []
    assert upward_imports({"sb3_dbc.envs.b": {"sb3_dbc.cli.a", "sb3_dbc.common.d"}}, layers) == [
        "sb3_dbc.envs.b (layer 2) imports sb3_dbc.cli.a (layer 1)",
        "sb3_dbc.envs.b (layer 2) imports sb3_dbc.common.d (layer 2)",
    ]


def test_the_architecture_page_lists_every_module_in_its_layer():
    graph = import_graph()
    layers = documented_layers()
    assert sorted(set(graph) - set(layers)) == [], f"modules {ARCHITECTURE.name} does not list"
    assert sorted(set(layers) - set(graph)) == [], f"{ARCHITECTURE.name} lists modules that do not exist"
    assert upward_imports(graph, layers) == [], f"imports that do not run down the layers of {ARCHITECTURE.name}"
