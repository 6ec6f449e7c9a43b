"""``scene.tessera``: the render settings. The names are a scripting contract:
lighting, shading, aa, aa_samples, texture_filter keep their names and values."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty


class TesseraSceneSettings(bpy.types.PropertyGroup):
    lighting: EnumProperty(
        name="Lighting",
        items=(("BLINN_PHONG", "Blinn-Phong", "Ambient + diffuse + specular with I/r² falloff"),
               ("UNLIT", "Unlit", "Base colour only (compare with Workbench's Flat lighting)")),
        default="BLINN_PHONG")
    shading: EnumProperty(
        name="Shading",
        items=(("FLAT", "Flat", "Light once per face, at its centroid with the face normal"),
               ("GOURAUD", "Gouraud", "Light the vertices, interpolate across the face"),
               ("PHONG", "Phong", "Interpolate normals and light every pixel")),
        default="PHONG")
    aa: EnumProperty(
        name="Anti-Aliasing",
        items=(("NONE", "None", "One sample per pixel, at its centre"),
               ("SSAA", "SSAA", "Supersampling: k x k shaded samples per pixel (4, 9 or 16), box resolve"),
               ("MSAA", "MSAA", "Multisampling: coverage and depth per sample, one shade per pixel per triangle"),
               ("FXAA", "FXAA", "FXAA 3.11 post-process on the finished image"),
               ("TAA", "TAA", "Temporal: jittered sub-frames accumulated into the frame")),
        default="MSAA")
    aa_samples: IntProperty(
        name="Samples",
        description="MSAA: samples per pixel (2, 4, 8, 16); SSAA: k x k (4, 9, 16); TAA: sub-frames",
        default=4, min=1, max=256)
    taa_carry_history: BoolProperty(
        name="Carry History",
        description="TAA in an animation: blend each frame's reprojected predecessor into it, following camera "
                    "and object motion (smoother; restarts at jumps, cuts and setting changes). Off: every frame "
                    "is the same image whether rendered alone or in sequence",
        default=False)
    texture_filter: EnumProperty(
        name="Texture Filter",
        items=(("NEAREST", "Nearest", "The texel under the pixel centre"),
               ("BILINEAR", "Bilinear", "Interpolate the four nearest texels"),
               ("TRILINEAR", "Trilinear", "Mipmaps: bilinear on the two levels around D = log2 L, blended"),
               ("ANISOTROPIC", "Anisotropic", "Up to 16 trilinear probes along the pixel footprint's long axis")),
        default="TRILINEAR")
    ambient: FloatProperty(
        name="Ambient", description="Scale of the world colour used as ambient light I_a",
        default=1.0, min=0.0, soft_max=4.0)
    threads: IntProperty(name="Threads", description="Worker threads (0 = all cores)", default=0, min=0, max=64)
    backface_culling: BoolProperty(name="Backface Culling", default=False)
    two_sided: BoolProperty(
        name="Two-Sided Lighting", description="Light back faces with the flipped normal, as Eevee does",
        default=True)
