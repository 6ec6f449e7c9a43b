"""Small shims over Blender API differences between 4.2 LTS and 5.x."""
import bpy

_NODES_ALWAYS = bpy.app.version >= (5, 0, 0)


def uses_nodes(idblock) -> bool:
    """Whether a material/world/light renders through its node tree.

    Blender 5.0 deprecates ``use_nodes`` (node trees are always used) and warns on access."""
    if idblock.node_tree is None:
        return False
    return True if _NODES_ALWAYS else bool(getattr(idblock, "use_nodes", True))
