"""The built extension holds the glue only: its entry point, the add-on's modules, the manifest
and the wheels it lists; and the bundled tessera wheel holds the renderer (``tessera/``) alone.

Read from the zip that scripts/build_extension.sh builds (the one the other add-on tests install).
"""
import ast
import io
import pathlib
import sys
import tomllib
import zipfile

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
# What a module of the extension may import: Blender's own modules, the standard library,
# and what Blender or the bundled wheels provide. The measuring tools' packages
# (flip-evaluator, scikit-image, matplotlib, tessera_tools) are not among them.
IMPORTABLE = {"bpy", "bmesh", "mathutils", "gpu", "gpu_extras", "bl_ui", "tessera", "numpy", "xatlas",
              "OpenImageIO"} | set(sys.stdlib_module_names)


@pytest.fixture(scope="module")
def archive(extension_zip):
    with zipfile.ZipFile(extension_zip) as z:
        yield z


def _manifest(archive):
    return tomllib.loads(archive.read("blender_manifest.toml").decode())


def test_the_zip_holds_the_entry_point_the_addon_modules_and_the_listed_wheels(archive):
    listed = archive.namelist()
    assert len(listed) == len(set(listed)), sorted(n for n in set(listed) if listed.count(n) > 1)
    names = set(listed)
    wheels = {w.removeprefix("./") for w in _manifest(archive)["wheels"]}
    glue = {n for n in names if n.startswith("addon/") and n.endswith(".py") and "__pycache__" not in n}
    unexpected = sorted(names - glue - wheels - {"__init__.py", "blender_manifest.toml"})
    assert not unexpected, f"the extension ships files that are not glue: {unexpected}"
    assert wheels <= names, sorted(wheels - names)
    checkout = {str(p.relative_to(REPO)) for p in (REPO / "addon").rglob("*.py") if "__pycache__" not in p.parts}
    assert checkout <= glue, f"add-on modules missing from the manifest's [build] paths: {sorted(checkout - glue)}"


def test_every_shipped_module_imports_only_what_ships_or_blender_has(archive):
    foreign = {}
    for name in archive.namelist():
        if not name.endswith(".py"):
            continue
        tree = ast.parse(archive.read(name), filename=name)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                roots = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                roots = [node.module.split(".")[0]]
            else:
                continue
            bad = [r for r in roots if r not in IMPORTABLE]
            if bad:
                foreign.setdefault(name, set()).update(bad)
    assert not foreign, f"modules that need packages the extension does not bundle: {foreign}"


def test_the_bundled_tessera_wheel_holds_the_renderer_alone(archive):
    [wheel] = [n for n in archive.namelist() if n.startswith("wheels/tessera-")]
    with zipfile.ZipFile(io.BytesIO(archive.read(wheel))) as inner:
        names = inner.namelist()
    dist_info = wheel.removeprefix("wheels/").split("-cp")[0] + ".dist-info/"
    others = [n for n in names if not (n.startswith("tessera/") or n.startswith(dist_info))]
    assert not others, f"the tessera wheel carries more than tessera/: {others}"
    sources = [n for n in names if n.endswith((".c", ".h")) or "__pycache__" in n]
    assert not sources, f"C sources or caches in the tessera wheel: {sources}"
    assert {"tessera/__init__.py", "tessera/cli.py", "tessera/_kernels.abi3.so"} <= set(names), names


def test_the_entry_point_imported_outside_blender_does_nothing():
    """pytest imports the checkout's root __init__.py (as ``__init__`` when the folder's name is no
    Python name, e.g. ``tessera-main``): with bpy importable it must neither fail nor import the add-on."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("__init__", REPO / "__init__.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert not hasattr(module, "register")
