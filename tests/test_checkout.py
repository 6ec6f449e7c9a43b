"""The tests run the checkout: ``tessera`` is core/ of this working tree with kernels built from
its sources as they are now, and the measuring tools and the add-on they drive are tools/ and
addon/ of this tree (scripts/setup.sh installs all three editable). conftest.py refuses to run
the suite otherwise; these tests show what it checks."""
import importlib.util
import pathlib

import tessera
from checkout import REPO, checkout_problem, kernel_sources


def test_tessera_and_its_kernels_come_from_core_of_this_checkout():
    assert pathlib.Path(tessera.__file__).resolve() == REPO / "core" / "__init__.py"
    assert pathlib.Path(tessera._kernels.__file__).resolve().parent == REPO / "core"
    assert checkout_problem() is None


def test_the_tools_and_their_addon_come_from_this_checkout():
    # found, not imported: both need bpy
    for name, folder in (("tessera_tools", "tools/tessera_tools"), ("tessera_addon", "addon")):
        spec = importlib.util.find_spec(name)
        assert spec is not None, f"{name} is not installed: run scripts/setup.sh"
        assert pathlib.Path(spec.origin).resolve() == REPO / folder / "__init__.py", spec.origin


def test_a_changed_kernel_source_makes_the_binary_stale():
    built = kernel_sources["digest"]()
    assert "module.c " in built and "limits.h " in built
    name = built.split(" ")[0]
    edited = built.replace(built.split("\n")[0], f"{name} {'0' * 64}", 1)
    problem = kernel_sources["stale"](REPO / "core", current=edited)
    assert problem and "rebuild: run scripts/setup.sh" in problem
    assert name in problem          # names the changed file
    assert kernel_sources["stale"](REPO / "core", current=built) is None
