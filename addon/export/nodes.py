"""Reading node graphs: where an input really comes from, and which output node counts."""


def linked_source(socket):
    """(node, socket) feeding an input, through reroutes; (None, None) when the
    input is unlinked or the link or node is muted."""
    link = socket.links[0] if socket.is_linked and socket.links else None
    while link is not None and not link.is_muted:
        node = link.from_node
        if node.bl_idname == "NodeReroute":
            inp = node.inputs[0]
            link = inp.links[0] if inp.is_linked and inp.links else None
            continue
        if node.mute:
            return None, None
        return node, link.from_socket
    return None, None


def output_node(tree, kind):
    """The output node of type ``kind`` that renders: the active one aimed at
    All or Eevee, else the first such, else the first unmuted one (or None)."""
    outs = [n for n in tree.nodes if n.bl_idname == kind and not n.mute]
    good = [n for n in outs if getattr(n, "target", "ALL") in ("ALL", "EEVEE")]
    return next((n for n in good if n.is_active_output), (good or outs or [None])[0])
