"""pytest plugin (``-p raster_digest_plugin``): the digest of every frame
``tessera.render`` returns, one line per frame in call order, written to the
file named by $TESSERA_RASTER_DIGESTS. test_raster_blocks.py runs the fuzz
and stability suites with it under each raster build and compares the files."""
import hashlib
import os

import numpy as np

import tessera


def frame_digest(frame):
    """SHA-256 of the frame's colour, depth, coverage and Cryptomatte's per-sample triangles
    (those it has), byte for byte."""
    h = hashlib.sha256()
    samples = getattr(frame, "cryptomatte", None)
    for name, a in (("color", frame.color), ("depth", frame.depth), ("coverage", frame.coverage),
                    ("sample_triangle", None if samples is None else samples.triangles)):
        h.update(name.encode())
        if a is not None:
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def pytest_configure(config):
    path = os.environ.get("TESSERA_RASTER_DIGESTS")
    if not path:
        return
    out = open(path, "w")
    render = tessera.render

    def digesting_render(*args, **kwargs):
        frame = render(*args, **kwargs)
        out.write(frame_digest(frame) + "\n")
        out.flush()
        return frame

    tessera.render = digesting_render
