"""Tessera's measuring tools, run in a Python that has ``bpy``:

    compare       ``tessera compare FILE.blend``: Tessera beside Workbench (and Eevee), with error maps
    aa_study      ``tessera report``: every AA method and texture filter, error against run time
    render_blend  ``tessera render FILE.blend``: a .blend rendered with Tessera from the command line
    render_frames ``tessera render FILE.blend --passes``: frames as data-set samples or images
    farm          ``tessera render FILE.blend --frames A-B``: a range over worker processes (farm_cluster,
                  farm_task, farm_child, farm_progress; the workers' render child is render_server,
                  each frame's record frame_records)

The command line of the core (``tessera.cli``) runs them as ``python -m tessera_tools.<module>``
in a child process, so the core never imports bpy. They drive Blender through the add-on of
this checkout (``addon/``, imported as ``tessera_addon``): its session helpers
(``tessera_addon.session``) and render settings (``tessera_addon.settings``), so a file opens
and renders here exactly as in Blender. ``matching`` holds the settings that make Workbench
and Eevee comparable with Tessera, ``metrics`` the error measures both tools report.
None of this ships in the Blender extension.
"""
