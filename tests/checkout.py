"""Whether the tests run this checkout: ``tessera`` is core/ of the working tree (scripts/setup.sh
installs it editable) and its compiled kernels were built from the sources as they are now."""
import importlib.util
import pathlib
import runpy

REPO = pathlib.Path(__file__).resolve().parents[1]
kernel_sources = runpy.run_path(str(REPO / "scripts" / "kernel_sources.py"))


def checkout_problem():
    """Why the tests would not run this checkout's renderer, or None."""
    spec = importlib.util.find_spec("tessera")
    if spec is None or not spec.origin:
        return "tessera is not installed: run scripts/setup.sh"
    package = pathlib.Path(spec.origin).resolve().parent
    if package != REPO / "core":
        return f"tessera is imported from {package}, not from this checkout's core/: run scripts/setup.sh"
    return kernel_sources["stale"](package)
