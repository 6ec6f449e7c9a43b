"""The C kernels' sources and their digest: setup.py writes it beside the compiled module as it
builds, and the tests compare it with the checkout's sources (a stale binary is never tested)."""
import hashlib
import pathlib

KERNELS = pathlib.Path(__file__).resolve().parents[1] / "core" / "kernels"
STAMP = "_kernels.sources"   # the digest's file, beside the compiled module
# The files compiled, each a translation unit that includes the others it needs
# (core/kernels/module.c): they share no hot inlining, so they compile in parallel,
# the longest first (on two cores the other two then take the second core).
TRANSLATION_UNITS = ("build_baseline.c", "build_avx2.c", "module.c")


def sources():
    """Every C source and header of the kernels, sorted."""
    return sorted(p for p in KERNELS.iterdir() if p.suffix in (".c", ".h"))


def translation_units(root=None):
    """The translation units' paths, relative to ``root`` (the checkout by default)."""
    root = pathlib.Path(root) if root is not None else KERNELS.parents[1]
    return [str((KERNELS / name).relative_to(root)) for name in TRANSLATION_UNITS]


def digest():
    """One line per source: its name and SHA-256."""
    return "".join(f"{p.name} {hashlib.sha256(p.read_bytes()).hexdigest()}\n" for p in sources())


def stale(binary_folder, current=None):
    """Why the kernels compiled into ``binary_folder`` are not those of the checkout's sources, or
    None when they are (``current``: the sources' digest, by default read now)."""
    stamp = pathlib.Path(binary_folder) / STAMP
    if not stamp.is_file():
        return f"{stamp} is missing (a binary built by another route); rebuild: run scripts/setup.sh"
    current = digest() if current is None else current
    if stamp.read_text() != current:
        built = dict(line.split(" ", 1) for line in stamp.read_text().splitlines())
        now = dict(line.split(" ", 1) for line in current.splitlines())
        changed = sorted(name for name in built.keys() | now.keys() if built.get(name) != now.get(name))
        return (f"the compiled kernels in {binary_folder} are stale: {', '.join(changed)} changed since they "
                "were built; rebuild: run scripts/setup.sh")
    return None
