"""Tessera's measuring tools, run in a Python that has ``bpy``:

    compare       ``tessera compare FILE.blend``: Tessera beside Workbench (and Eevee), with error maps
    aa_study      ``tessera report``: every AA method and texture filter, error against run time
    render_blend  ``tessera render FILE.blend``: a .blend rendered with Tessera from the command line
    render_frames ``tessera render FILE.blend --passes``: frames as data-set samples or images
    frame_records, frame_inputs, frame_output  each frame's record, the files it read, its checked writes

A frame range over worker processes (``tessera render FILE.blend --frames A-B``) is the farm,
a package of its own beside this one (``tessera_farm``), rendering its frames with render_frames.

The command line of the core (``tessera.cli``) runs them in a child process (``python -m``), so
the core never imports bpy; it finds each by name in the entry points this project declares
(``tessera.blender_commands`` in tools/pyproject.toml). They drive Blender through the add-on of
this checkout (``addon/``, imported as ``tessera_addon``): its session helpers
(``tessera_addon.session``) and render settings (``tessera_addon.settings``), so a file opens
and renders here exactly as in Blender. ``matching`` holds the settings that make Workbench
and Eevee comparable with Tessera, ``metrics`` the error measures both tools report.
None of this ships in the Blender extension.
"""
