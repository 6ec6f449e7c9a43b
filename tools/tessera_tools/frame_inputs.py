"""The external files a frame reads, with their state (frame_records.file_state), for the
frame's record: a resumed job renders a frame again when one of them has changed since
(tessera_farm.resume), as it does for a changed .blend.

What counts: every file the .blend points to outside itself (``bpy.utils.blend_paths``:
linked libraries, images, caches such as Alembic or USD files, volumes, fonts, sounds,
movie clips), each image sequence's file of this frame instead of the sequence's first
(the frame an Image Texture node's image user shows, by the add-on's rule), and a folder
(a disk cache) by its listing. Packed data is in the .blend, whose SHA-256 the job's
manifest holds. A file missing now is recorded as missing (None), so that its appearance
later counts as a change.
"""
from __future__ import annotations

import os

from .frame_records import file_state

IMAGE_NODES = ("ShaderNodeTexImage", "ShaderNodeTexEnvironment")


class InputDigests:
    """File states kept by the file's size, times and inode, so that a render child hashes a
    texture once, not once a frame, and again only when it changes."""

    def __init__(self):
        self.known: dict = {}

    def state(self, path: str):
        try:
            st = os.stat(path)
            key = (st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns)
        except OSError:
            key = None
        if key is not None and path in self.known and self.known[path][0] == key:
            return self.known[path][1]
        value = file_state(path)
        self.known[path] = (key, value)
        return value

    def digests(self, bpy, frame: int) -> dict:
        """path -> file_state of every external file a render of frame ``frame`` reads."""
        return {path: self.state(path) for path in sorted(input_files(bpy, frame))}


def _image_nodes(bpy):
    trees = [m.node_tree for m in bpy.data.materials] + [w.node_tree for w in bpy.data.worlds]
    trees += [getattr(light, "node_tree", None) for light in bpy.data.lights] + list(bpy.data.node_groups)
    for tree in trees:
        for node in getattr(tree, "nodes", ()) if tree is not None else ():
            if node.bl_idname in IMAGE_NODES and node.image is not None:
                yield node


def input_files(bpy, frame: int) -> set:
    """The absolute paths of the external files that a render of ``frame`` reads."""
    from tessera_addon.export.textures import image_path, node_frame, sequence_frame_path  # noqa: PLC0415

    sequences = {os.path.normpath(image_path(image)) for image in bpy.data.images
                 if image.source == "SEQUENCE" and image.filepath}
    found = {os.path.normpath(p) for p in bpy.utils.blend_paths(absolute=True, packed=False, local=False) if p}
    found -= sequences
    for node in _image_nodes(bpy):
        image = node.image
        if image.source == "SEQUENCE" and image.packed_file is None and image.filepath:
            number = node_frame(node.image_user, frame)
            found.add(os.path.normpath(sequence_frame_path(image_path(image), number)))
    return found
