"""A sample's .npz (tessera.dataset.write_npz): numpy.savez's layout, each array deflated, read
back by numpy.load as written; ``compressed=False`` stores them as they are."""
import zipfile

import numpy as np

import tessera
from tessera.dataset import write_npz, write_sample
from tessera.shapes import uv_sphere

W, H = 96, 64


def rendered():
    camera = tessera.Camera(tessera.look_at((0.0, -4.0, 1.0), (0.0, 0.0, 0.0)),
                            tessera.perspective(0.9, W / H, 0.1, 50.0))
    positions, triangles, _ = uv_sphere(24, 12, 1.0)
    scene = tessera.Scene([tessera.Mesh(positions.astype(np.float32), triangles, name="ball")],
                          [tessera.Material("m", kd=(0.5, 0.5, 0.5))], [], camera)
    frame = tessera.render(scene, tessera.RenderSettings(width=W, height=H,
                                                         passes=("depth", "normal", "uv", "triangle")))
    return frame, camera


def test_the_npz_is_deflated_and_reads_back_as_written(tmp_path):
    frame, camera = rendered()
    _, npz, _ = write_sample(tmp_path / "f", frame, camera)
    with zipfile.ZipFile(npz) as z:
        members = z.infolist()
        assert {m.compress_type for m in members} == {zipfile.ZIP_DEFLATED}
        assert sum(m.compress_size for m in members) < sum(m.file_size for m in members) / 2
    with np.load(npz) as arrays:
        for name in ("color", "depth", "normal", "uv", "triangle"):
            stored = arrays[name]
            assert stored.dtype == getattr(frame, name).dtype and np.array_equal(stored, getattr(frame, name),
                                                                                 equal_nan=True), name
    write_npz(tmp_path / "stored.npz", frame, camera, compressed=False)
    with zipfile.ZipFile(tmp_path / "stored.npz") as z:
        assert {m.compress_type for m in z.infolist()} == {zipfile.ZIP_STORED}
    with np.load(npz) as deflated, np.load(tmp_path / "stored.npz") as stored:
        assert deflated.files == stored.files
        assert all(np.array_equal(deflated[k], stored[k], equal_nan=True) for k in stored.files)
    assert (tmp_path / "stored.npz").stat().st_size > 2 * (tmp_path / "f.npz").stat().st_size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.exr", "f.json", "f.npz", "stored.npz"]

