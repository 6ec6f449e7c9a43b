"""``scene.tessera``: the render settings. The names are a scripting contract:
lighting, shading, aa, aa_samples, texture_filter keep their names and values.

``aa_samples`` is one number for three modes that take different counts
(MSAA 1, 2, 4, 8, 16; SSAA 4, 9, 16; TAA 1-256). Switching ``aa`` in the UI
moves it to the nearest count the new mode takes; a script that sets an
invalid pair renders with the nearest valid count and a warning that says so
(``samples_for``), never fails at render time.
"""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from tessera.scene import MSAA_COUNTS, SSAA_COUNTS

TAA_MAX_SUBFRAMES = 256
AA_COUNTS = {"MSAA": MSAA_COUNTS, "SSAA": SSAA_COUNTS, "TAA": tuple(range(1, TAA_MAX_SUBFRAMES + 1))}


def samples_for(aa: str, samples: int):
    """(the count ``aa`` renders with, a warning or None): the nearest count the mode
    takes, ties to the smaller (cheaper) one."""
    allowed = AA_COUNTS.get(aa)
    if allowed is None or samples in allowed:
        return samples, None
    nearest = min(allowed, key=lambda n: (abs(n - samples), n))
    return nearest, (f"{aa} takes {', '.join(map(str, allowed)) if aa != 'TAA' else f'1-{TAA_MAX_SUBFRAMES}'} "
                     f"samples: aa_samples {samples} rendered as {nearest}")


def _snap_samples(props, _context):
    value, note = samples_for(props.aa, props.aa_samples)
    if note is not None:
        props.aa_samples = value


class TesseraSceneSettings(bpy.types.PropertyGroup):
    lighting: EnumProperty(
        name="Lighting",
        items=(("BLINN_PHONG", "Blinn-Phong", "Ambient + diffuse + specular with I/r² falloff"),
               ("UNLIT", "Unlit", "Base colour + emission, as under a white ambient light of 1 (compare with Workbench's Flat lighting)")),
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
        default="MSAA", update=_snap_samples)
    aa_samples: IntProperty(
        name="Samples",
        description="MSAA: samples per pixel (1, 2, 4, 8, 16); SSAA: k x k (4, 9, 16); TAA: sub-frames (1-256)",
        default=4, min=1, max=TAA_MAX_SUBFRAMES)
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
    memory_budget: FloatProperty(
        name="Memory Budget",
        description="Most memory a render may take, in GiB, checked before anything is loaded; "
                    "0 = three quarters of this machine's memory, at most what is free when the render starts",
        default=0.0, min=0.0, soft_max=256.0, precision=1)
    unwrap_time_limit: FloatProperty(
        name="Unwrap Time Limit",
        description="Seconds an xatlas unwrap of a mesh without UVs may take before the render gives up on it "
                    "and uses a box projection",
        default=60.0, min=0.1, soft_max=600.0, unit="TIME_ABSOLUTE")
    backface_culling: BoolProperty(name="Backface Culling", default=False)
    passes_only: BoolProperty(
        name="Passes Only",
        description="Render the data passes (depth, normals, ids, ...) without lighting, textures or vertex "
                    "colours: Combined holds each surface's flat base colour. For data sets",
        default=False)
    two_sided: BoolProperty(
        name="Two-Sided Lighting", description="Light back faces with the flipped normal, as Eevee does",
        default=True)
    viewport_samples: IntProperty(
        name="Viewport Samples",
        description="3D view in Rendered mode: jittered sub-frames accumulated (TAA) once the view rests; "
                    "1 = one frame, no anti-aliasing",
        default=16, min=1, max=TAA_MAX_SUBFRAMES)
    viewport_resolution_scale: FloatProperty(
        name="Resolution Scale",
        description="3D view in Rendered mode: fraction of the region's pixels rendered (on top of Blender's "
                    "viewport pixel size); the image is scaled up to the region",
        default=1.0, min=0.1, max=1.0, subtype="FACTOR")
    viewport_navigation: EnumProperty(
        name="Navigation Pixel Size",
        description="3D view in Rendered mode: while the view moves, each change is shown first at this "
                    "fraction of the resolution",
        items=(("1", "1x", "Full resolution"), ("2", "2x", "Half resolution"),
               ("4", "4x", "Quarter resolution"), ("8", "8x", "One eighth")),
        default="2")



class TesseraViewLayerSettings(bpy.types.PropertyGroup):
    """``view_layer.tessera``: passes beyond Cycles' own, written beside them."""
    use_pass_distance: BoolProperty(
        name="Distance",
        description="Euclidean distance from the camera centre to the surface (the Depth pass is the axial "
                    "camera z); 1e10 for background. Not anti-aliased: the pixel's one surface",
        default=False)
    use_pass_normal_camera: BoolProperty(
        name="Normal (Camera)",
        description="The shading normal in the camera's axes, Blender's and OpenGL's: x right, y up, z towards "
                    "the camera (a surface facing the camera is (0, 0, 1)); 0 for background. Not anti-aliased",
        default=False)
    use_pass_instance: BoolProperty(
        name="Instance ID",
        description="A number per depsgraph instance (objects, collection and geometry-node instances): the "
                    "instance's rank among the frame's instances sorted by (instancer, object, persistent id), "
                    "from 1; 0 for background. Not anti-aliased",
        default=False)
