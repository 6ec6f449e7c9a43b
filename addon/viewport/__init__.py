"""The 3D view's Rendered mode: the engine's view_update and view_draw call
the plain functions and classes here (a RenderEngine cannot be made from
Python, so these are what the tests drive).

* camera.py  the view's camera, size and border from the region's matrices
* sync.py    the exported scene kept between updates, re-exported only where
             ``depsgraph.updates`` says it changed
* session.py one 3D view's state: sync on the main thread, requests to the
             progressive worker (tessera.ProgressiveRenderer), frames to draw
* draw.py    the frame as a GPU texture, drawn with Blender's display transform
"""
