"""The core's modules import each other top-down: no circle, and never bpy."""
import ast
import pathlib

CORE = pathlib.Path(__file__).resolve().parents[1] / "core"


def import_graph() -> dict:
    """{module: modules of core it imports}, from the source (any nesting level)."""
    graph = {}
    for path in sorted(CORE.glob("*.py")):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                deps.update([node.module.split(".")[0]] if node.module else [a.name for a in node.names])
        graph[path.stem] = deps & {p.stem for p in CORE.glob("*.py")} - {"__init__", path.stem}
    return graph


def test_core_imports_have_no_circle():
    graph, done, cycles = import_graph(), set(), []

    def visit(module, path):
        for dep in sorted(graph[module]):
            if dep in path:
                cycles.append(path[path.index(dep):] + [dep])
            elif dep not in done:
                visit(dep, path + [dep])
        done.add(module)

    for module in graph:
        if module not in done:
            visit(module, [module])
    assert not cycles, cycles


def test_core_never_imports_bpy():
    for path in CORE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.split(".")[0] in ("bpy", "mathutils", "bl_ext") for n in names), path.name


ROOT = CORE.parent


def imported_top_names(path) -> set:
    """The top-level names of every absolute import in ``path``, at any nesting level."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_each_layer_imports_only_those_below_it():
    """addon/ -> core/ only; core/ none of the three above it; the farm reaches Blender only
    through its render child (render_server, which imports bpy) and the frame writer."""
    above_core = {"tessera_addon", "tessera_tools", "tessera_farm"}
    for path in CORE.rglob("*.py"):
        assert not imported_top_names(path) & above_core, path
    for path in (ROOT / "addon").rglob("*.py"):
        assert not imported_top_names(path) & {"tessera_tools", "tessera_farm"}, path
    for path in (ROOT / "tools" / "tessera_farm").glob("*.py"):
        if path.name != "render_server.py":
            assert not imported_top_names(path) & {"bpy", "tessera_addon"}, path
