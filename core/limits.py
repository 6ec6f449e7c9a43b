"""Limits, record layouts and codes shared with the C kernels.

Each is defined once, in core/kernels/limits.h and records.h, and exported by
the compiled module; this module only reads them from tessera._kernels under
the same names, so setup code can say ``L.MAT_KD`` and the two sides cannot
drift apart. The mode codes also come as dicts by mode name (WRAP_CODES,
FILTER_CODES, LIGHTING_CODES, SHADING_CODES), in code order.
"""
from . import _kernels

_PREFIXES = ("MAT_", "LIGHT_", "P_", "F_", "S_", "WRAP_", "FILTER_", "LIGHTING_", "SHADING_", "PIECE_")
_LIMITS = ("SUBPIXEL_BITS", "SUBPIXEL_ONE", "GUARD_BAND", "TILE_SIZE", "MAX_SAMPLES", "MAX_THREADS",
           "MAX_ANISOTROPY", "LIGHT_MIN_DISTANCE", "COLOR_MAX", "MESH_NONE",
           "MATERIAL_STRIDE", "LIGHT_STRIDE", "INT_PARAMS", "FLOAT_PARAMS", "STATS_COUNT")

# every exported constant, by its C name
KERNEL_CONSTANTS = {name: getattr(_kernels, name) for name in dir(_kernels)
                    if (name.startswith(_PREFIXES) or name in _LIMITS) and not name.endswith("_CODES")}
globals().update(KERNEL_CONSTANTS)

WRAP_CODES = dict(_kernels.WRAP_CODES)
FILTER_CODES = dict(_kernels.FILTER_CODES)
LIGHTING_CODES = dict(_kernels.LIGHTING_CODES)
SHADING_CODES = dict(_kernels.SHADING_CODES)
