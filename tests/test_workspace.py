"""The workspace: scratch arrays reused across renders, never while someone holds them."""
import numpy as np
import pytest

import tessera
from tessera.demo import demo_scene
from tessera.workspace import KEEP_RENDERS, Workspace, WORKSPACE


def test_an_array_is_reused_only_once_nobody_holds_it():
    ws = Workspace()
    a = ws.empty("x", (100, 3), np.float32)
    a[:] = 7
    b = ws.empty("x", (100, 3), np.float32)           # a is held: a new buffer
    assert not np.shares_memory(a, b)
    view = a[10:20]
    del a
    c = ws.empty("x", (100, 3), np.float32)           # a's view still holds its buffer
    assert not np.shares_memory(c, view) and (view == 7).all()
    del b, c, view
    d = ws.empty("x", (50, 3), np.float32)            # smaller fits in a free buffer
    assert d.shape == (50, 3) and d.flags.c_contiguous and d.ctypes.data % 64 == 0


def test_buffers_of_different_tags_start_at_different_cache_sets():
    ws = Workspace()
    offsets = {ws.empty(tag, 1 << 20, np.float32).ctypes.data % 4096 for tag in ("xy", "bbox", "depth", "screen")}
    assert len(offsets) == 4


def test_unused_buffers_are_released_after_a_few_renders():
    ws = Workspace()
    ws.empty("big", 1 << 20, np.float64)
    assert ws.held_bytes() >= 8 << 20
    for _ in range(KEEP_RENDERS + 1):
        ws.next_render()
    assert ws.held_bytes() == 0


def test_a_frame_kept_by_the_caller_is_not_overwritten_by_the_next_render():
    scene = demo_scene(64, 48)
    settings = tessera.RenderSettings(64, 48)
    first = tessera.render(scene, settings)
    kept = first.color.copy()
    moved = tessera.render(scene, tessera.RenderSettings(64, 48, background=(1, 0, 0, 1)))
    assert np.array_equal(first.color, kept) and not np.array_equal(moved.color, kept)
    assert WORKSPACE.held_bytes() > 0


def test_a_buffer_much_larger_than_asked_is_not_pinned_by_small_requests():
    ws = Workspace()
    ws.empty("xy", 1 << 25, np.float32)
    for _ in range(KEEP_RENDERS + 3):
        ws.next_render()
        ws.empty("xy", 10, np.float32)
    assert ws.held_bytes() < 1 << 20


def test_the_free_reference_count_is_measured_not_assumed():
    from tessera import workspace
    ws = Workspace()
    a = ws.empty("t", 100, np.uint8)
    b = ws.empty("t", 100, np.uint8)        # a is held: must not be handed out again
    assert not np.shares_memory(a, b)
    del a
    c = ws.empty("t", 100, np.uint8)        # a's buffer is free now (b is still held)
    assert not np.shares_memory(b, c)
    assert workspace._FREE_REFS >= 2


def test_read_only_zeros_are_shared_never_written_and_released_with_the_rest():
    ws = Workspace()
    a = ws.zeros_read_only("no uv", (1000, 6), np.float32)
    b = ws.zeros_read_only("no uv", (900, 6), np.float32)     # a is held, and still shared: nobody can write it
    assert np.shares_memory(a, b) and not a.flags.writeable and not (a != 0).any()
    assert a.ctypes.data % 64 == 0
    with pytest.raises(ValueError, match="read-only"):
        b[0, 0] = 1
    assert not np.shares_memory(ws.zeros_read_only("no uv", (100000, 6), np.float32), a)   # too small: a new one
    for _ in range(KEEP_RENDERS + 1):
        ws.next_render()
    assert ws.held_bytes() == 0


def test_a_scene_without_uvs_reads_shared_zeros_frame_after_frame():
    from tessera.transform import assemble_corners
    scene = demo_scene(64, 48)
    for mesh in scene.meshes:
        mesh.uvs = None
    cam = scene.camera
    first = assemble_corners(scene, cam.projection @ cam.view, np.zeros(3), cam)
    second = assemble_corners(scene, cam.projection @ cam.view, np.zeros(3), cam)
    assert not first.uv.flags.writeable and np.shares_memory(first.uv, second.uv) and not first.uv.any()
