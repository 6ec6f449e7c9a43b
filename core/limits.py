"""Limits, record layouts and codes shared with the C kernels.

Each is defined once, in core/kernels/limits.h and records.h, and exported by
the compiled module (_kernels.CONSTANTS); this module takes them from there
under their C names (SUBPIXEL_BITS, MAT_KD, P_SAMPLES, F_AMBIENT, S_SHADES,
LIGHT_SPOT, PIECE_WHOLE, MESH_NONE, ...), so setup code can say ``L.MAT_KD``
and the two sides cannot drift apart. The mode codes also come as dicts by
mode name, in code order: WRAP_CODES, FILTER_CODES, LIGHTING_CODES,
SHADING_CODES.
"""
from . import _kernels

KERNEL_CONSTANTS = dict(_kernels.CONSTANTS)
globals().update(KERNEL_CONSTANTS)

WRAP_CODES = dict(_kernels.WRAP_CODES)
FILTER_CODES = dict(_kernels.FILTER_CODES)
LIGHTING_CODES = dict(_kernels.LIGHTING_CODES)
SHADING_CODES = dict(_kernels.SHADING_CODES)
