"""Tessera: a software rasterizer with a NumPy/C core.

The pipeline follows the rasterization and shading notes stage by stage:
camera/viewport (camera.py), clipping (clip.py), rasterization (raster.py,
kernels/raster.c), the depth buffer (depth.py), perspective-correct
interpolation (interpolate.py), Blinn-Phong shading (shade.py), texture
mapping with mipmaps (texture.py), anti-aliasing (aa.py; TAA in temporal.py) and output (post.py).
This package never imports bpy; the Blender add-on lives in addon/.
"""
from . import _kernels  # noqa: F401 - the compiled kernels, loaded first

from .camera import look_at, orthographic, perspective, viewport_matrix  # noqa: E402
from .pipeline import (Frame, MemoryBudgetError, RenderCancelled, check_budget, estimate_memory,  # noqa: E402
                       frame_memory, render)
from .report import RenderReport  # noqa: E402
from .scene import (Camera, Material, Mesh, PointLight, RenderSettings, Scene,  # noqa: E402
                    SpotLight, SunLight, default_memory_budget)
from .texture import Texture  # noqa: E402
from . import aa, post  # noqa: E402,F401  (tessera.aa.TemporalHistory, tessera.post.write_image)

__version__ = "0.1.0"

__all__ = [
    "Camera", "Frame", "Material", "MemoryBudgetError", "Mesh", "PointLight", "RenderCancelled", "RenderReport",
    "RenderSettings", "Scene", "SpotLight", "SunLight", "Texture", "check_budget", "default_memory_budget",
    "estimate_memory", "frame_memory", "look_at", "orthographic", "perspective", "render", "viewport_matrix",
]
