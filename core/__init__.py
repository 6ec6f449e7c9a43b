"""Tessera: a software rasterizer with a NumPy/C core.

The pipeline follows the rasterization and shading notes stage by stage:
the transform (transform.py), camera/viewport (camera.py), clipping
(clip.py), rasterization (raster.py, kernels/raster.c), the depth buffer
(depth.py), perspective-correct interpolation (interpolate.py), Blinn-Phong
shading (shade.py), texture mapping with mipmaps (texture.py), sample
positions (samples.py), anti-aliasing (aa.py; TAA in temporal.py), the entry
point (renderer.py), progressive rendering for a live view (progressive.py)
and output (post.py; a data set's sample with its conventions: dataset.py); docs/architecture.md has the map.
This package never imports bpy; the Blender add-on lives in addon/.
"""
from . import _kernels  # noqa: F401 - the compiled kernels, loaded first
from .camera import look_at, orthographic, perspective, viewport_matrix
from .frame import Frame, RenderCancelled
from .passes import Mist
from .progressive import ProgressiveRenderer, ViewFrame
from .budget import MemoryBudgetError, check_budget, estimate_memory, frame_memory
from .renderer import render
from .report import RenderReport
from .scene import (Camera, Material, Mesh, MeshPose, PointLight, RenderSettings, Scene,
                    SpotLight, SunLight, default_memory_budget)
from .texture import Texture
from . import aa, post  # noqa: F401  (tessera.aa.TemporalHistory, tessera.post.write_image)

__version__ = "0.1.0"

__all__ = [
    "Camera", "Frame", "Material", "MemoryBudgetError", "Mesh", "MeshPose", "Mist", "PointLight", "ProgressiveRenderer", "RenderCancelled", "RenderReport",
    "RenderSettings", "Scene", "SpotLight", "SunLight", "Texture", "ViewFrame", "check_budget", "default_memory_budget",
    "estimate_memory", "frame_memory", "look_at", "orthographic", "perspective", "render", "viewport_matrix",
]
