"""Limits and record layouts shared with the C kernels (core/kernels/limits.h).

The values are repeated here so that setup code reads them by name; importing
tessera checks them against the compiled module so the two never drift.
"""
SUBPIXEL_BITS = 8
SUBPIXEL_ONE = 1 << SUBPIXEL_BITS
GUARD_BAND = 16384
TILE_SIZE = 64
MAX_SAMPLES = 16
MAX_THREADS = 64
LIGHT_MIN_DISTANCE = 1e-4

# material record (float32)
MAT_KA, MAT_KD, MAT_KS, MAT_SHININESS, MAT_EMISSION = 0, 3, 6, 9, 10
MAT_TEXTURE, MAT_WRAP, MAT_FILTER, MAT_KA_FOLLOWS_KD, MAT_HAS_SPECULAR, MAT_HOLDOUT = 13, 14, 15, 16, 17, 18
MATERIAL_STRIDE = 20

# light record (float32)
LIGHT_TYPE, LIGHT_POSITION, LIGHT_DIRECTION, LIGHT_INTENSITY = 0, 1, 4, 7
LIGHT_COS_OUTER, LIGHT_COS_INNER = 10, 11
LIGHT_STRIDE = 12
LIGHT_POINT, LIGHT_SUN, LIGHT_SPOT = 0, 1, 2

WRAP_CODES = {"REPEAT": 0, "EXTEND": 1, "CLIP": 2, "MIRROR": 3}
FILTER_CODES = {"NEAREST": 0, "BILINEAR": 1, "TRILINEAR": 2, "ANISOTROPIC": 3}
MAX_ANISOTROPY = 16
# ScreenTriangles.piece: the original corners in order, vertices 1 and 2
# swapped, or (>= 0) a row of ScreenTriangles.piece_bary
PIECE_WHOLE, PIECE_SWAPPED = -1, -2
LIGHTING_CODES = {"BLINN_PHONG": 0, "UNLIT": 1}
SHADING_CODES = {"FLAT": 0, "GOURAUD": 1, "PHONG": 2}

# integer frame parameters
(P_WIDTH, P_HEIGHT, P_SAMPLES, P_TILES_X, P_TILES_Y,
 P_LIGHTING, P_SHADING, P_N_LIGHTS, P_N_MATERIALS, P_THREADS,
 P_HAS_TEXTURES, P_NEED_UV_DERIVATIVES, P_HAS_COLORS, P_TWO_SIDED, P_ORTHOGRAPHIC,
 P_PASS_DEPTH, P_PASS_NORMAL, P_PASS_UV, P_SKIP_UNUSED, P_PASS_COVERAGE,
 P_REGION_X0, P_REGION_Y0, P_REGION_X1, P_REGION_Y1,
 P_PASS_MESH_INDEX) = range(25)
INT_PARAMS = 25
# the mesh_index pass where no triangle covers a pixel
MESH_NONE = -1

# float frame parameters
F_AMBIENT, F_EYE, F_FORWARD, F_BACKGROUND, F_VIEW_ROW_Z, F_LOD_BIAS = 0, 3, 6, 9, 13, 17
FLOAT_PARAMS = 18

# statistics (int64)
(S_TRIANGLES_BINNED, S_SAMPLES_TESTED, S_SAMPLES_WRITTEN, S_PIXELS_SHADED,
 S_SHADES, S_RASTER_NS, S_SHADE_NS, S_TILES) = range(8)
STATS_COUNT = 8


def check_against(kernels) -> None:
    """Raise ImportError if the compiled kernels disagree with these values."""
    for name in ("SUBPIXEL_BITS", "GUARD_BAND", "TILE_SIZE", "MAX_SAMPLES", "MAX_THREADS",
                 "MATERIAL_STRIDE", "LIGHT_STRIDE", "INT_PARAMS", "FLOAT_PARAMS", "STATS_COUNT", "MAX_ANISOTROPY",
                 "PIECE_WHOLE", "PIECE_SWAPPED", "P_PASS_MESH_INDEX", "MESH_NONE"):
        if getattr(kernels, name) != globals()[name]:
            raise ImportError(f"tessera: compiled kernels disagree on {name} "
                              f"({getattr(kernels, name)} != {globals()[name]}); rebuild the package")
