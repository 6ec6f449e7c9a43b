"""Cryptomatte (Psyop's specification, 1.2), from the exact coverage of each pixel's samples.

Each name (an object's, a material's) is hashed with MurmurHash3_x86_32, seed 0,
over its UTF-8 bytes; the 32 bits become a float32 id, with bit 23 flipped where
the exponent would be 0 or 255 (no denormals, infinities or NaNs: the same as
clamping the exponent to [1, 254], which Blender does). Per pixel, every name
seen by its samples gets the coverage ``samples it covers / samples per pixel``
(MSAA's coverage samples, SSAA's sub-samples; one sample without AA), exact; the
names are ranked by coverage, ties by the name's Unicode order, and ``levels``
ranks kept, two per RGBA layer: ``<Type>00`` holds rank 0's id and coverage in R
and G, rank 1's in B and A, and so on. Background samples count for no name: a
pixel's coverages add up to its covered share. Unused ranks are (0, 0).

The header's metadata: ``cryptomatte/<key>/name|hash|conversion|manifest``,
``key`` the first 7 hex digits of the type name's hash (as Blender and Cycles
write it), the manifest a JSON object name -> the 8 hex digits of the float id's
bits (the specification's; Blender reads it too).
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

# core pass name -> the Cryptomatte type name (Blender's pass names)
TYPES = {"cryptomatte_object": "CryptoObject", "cryptomatte_material": "CryptoMaterial",
         "cryptomatte_asset": "CryptoAsset"}
# the types keyed by the pixel's mesh (its object, or the object's asset); the rest by its material
_BY_MESH = ("cryptomatte_object", "cryptomatte_asset")
HASH = "MurmurHash3_32"
CONVERSION = "uint32_to_float32"

_MASK = 0xFFFFFFFF
_C1, _C2 = 0xCC9E2D51, 0x1B873593


def _rotl(x: int, r: int) -> int:
    return ((x << r) | (x >> (32 - r))) & _MASK


def murmur3_32(data: bytes, seed: int = 0) -> int:
    """MurmurHash3_x86_32 (Austin Appleby's published algorithm) of ``data``, as an unsigned int."""
    h = seed & _MASK
    n = len(data)
    body = n - n % 4
    for (k,) in struct.iter_unpack("<I", data[:body]):
        k = _rotl((k * _C1) & _MASK, 15) * _C2 & _MASK
        h = (_rotl(h ^ k, 13) * 5 + 0xE6546B64) & _MASK
    tail = data[body:]
    if tail:
        k = int.from_bytes(tail, "little")
        h ^= _rotl((k * _C1) & _MASK, 15) * _C2 & _MASK
    h ^= n
    h ^= h >> 16
    h = (h * 0x85EBCA6B) & _MASK
    h ^= h >> 13
    h = (h * 0xC2B2AE35) & _MASK
    return h ^ (h >> 16)


def name_hash(name: str) -> int:
    return murmur3_32(name.encode("utf-8"))


def float_bits(hash32: int) -> int:
    """The bits of the float32 id of a 32-bit hash: bit 23 flipped where the exponent is 0 or 255."""
    exponent = (hash32 >> 23) & 0xFF
    return hash32 ^ (1 << 23) if exponent in (0, 255) else hash32


def name_id(name: str) -> np.float32:
    """The float32 id the pixels hold for ``name``."""
    return np.array([float_bits(name_hash(name))], np.uint32).view(np.float32)[0]


def manifest(names) -> dict:
    """name -> the 8 hex digits of its float id's bits, sorted by name."""
    return {name: f"{float_bits(name_hash(name)):08x}" for name in sorted(set(names))}


def metadata(type_name: str, names) -> dict:
    """The header attributes of one Cryptomatte type (``type_name``: e.g. "CryptoObject",
    or "ViewLayer.CryptoObject" as Blender names its layers)."""
    prefix = f"cryptomatte/{name_hash(type_name):08x}"[:19] + "/"
    return {prefix + "name": type_name, prefix + "hash": HASH, prefix + "conversion": CONVERSION,
            prefix + "manifest": json.dumps(manifest(names), ensure_ascii=False, separators=(",", ":"))}


@dataclass
class CryptomatteLayer:
    """One Cryptomatte type of a frame: ``ids`` and ``coverage`` (H, W, levels) float32, top row first,
    rank 0 first; ``names``, every name the type can hold (its manifest)."""
    type_name: str
    ids: np.ndarray
    coverage: np.ndarray
    names: tuple

    def rgba(self, layer: int) -> np.ndarray:
        """``<Type><layer:02d>`` as (H, W, 4): ranks 2 layer and 2 layer + 1, (id, coverage) each."""
        H, W, levels = self.ids.shape
        out = np.zeros((H, W, 4), np.float32)
        for k, rank in enumerate((2 * layer, 2 * layer + 1)):
            if rank < levels:
                out[..., 2 * k], out[..., 2 * k + 1] = self.ids[..., rank], self.coverage[..., rank]
        return out

    @property
    def layer_count(self) -> int:
        return (self.ids.shape[2] + 1) // 2

    def matte(self, names: Sequence[str]) -> np.ndarray:
        """The coverage of ``names`` per pixel, as a compositor's Cryptomatte node keys it."""
        wanted = np.array([name_id(n) for n in names], np.float32)
        return np.where(np.isin(self.ids, wanted) & (self.coverage > 0), self.coverage, 0).sum(axis=2,
                                                                                          dtype=np.float32)


def _rank_rows(g: np.ndarray, n_groups: int, levels: int) -> tuple:
    """Rows of groups (m, S), -1 for none: each row's ``levels`` groups covering most samples,
    ties to the lower group, as (group (m, levels) int32, -1 past the row's; count (m, levels))."""
    m, S = g.shape
    group = np.full((m, levels), -1, np.int32)
    count = np.zeros((m, levels), np.int32)
    g = np.sort(g, axis=1)
    counts = (g[:, :, None] == g[:, None, :]).sum(axis=2)
    first = np.ones_like(g, bool)
    first[:, 1:] = g[:, 1:] != g[:, :-1]
    # larger is better: the count, then the lower group; -1 for repeats and the background
    score = np.where(first & (g >= 0), counts.astype(np.int64) * (n_groups + 1) + (n_groups - g), -1)
    keep = min(levels, S)
    order = np.argsort(-score, axis=1, kind="stable")[:, :keep]
    best = np.take_along_axis(score, order, axis=1) >= 0
    group[:, :keep] = np.where(best, np.take_along_axis(g, order, axis=1), -1)
    count[:, :keep] = np.where(best, np.take_along_axis(counts, order, axis=1), 0)
    return group, count


def rank_groups(groups: np.ndarray, n_groups: int, levels: int, mixed=None) -> tuple:
    """Per pixel of ``groups`` (H, W, S) int32 (the group each sample shows, -1 for none):
    the ``levels`` groups covering most samples, ties to the lower group, as
    (group (H, W, levels) int32, -1 past the pixel's groups; count (H, W, levels) int32).
    ``mixed``: the flat indices of the only pixels whose samples may differ (the rest are ranked
    from their first sample); by default found here."""
    H, W, S = groups.shape
    flat = groups.reshape(-1, S)
    if mixed is None:
        mixed = np.flatnonzero(~(flat == flat[:, :1]).all(axis=1))
    group, count = _ranked_first(flat[:, 0], S, levels)
    if len(mixed):
        group[mixed], count[mixed] = _rank_rows(flat[mixed], n_groups, levels)
    return group.reshape(H, W, levels), count.reshape(H, W, levels)


def _ranked_first(first: np.ndarray, samples: int, levels: int) -> tuple:
    """Pixels whose every sample shows the group ``first``: rank 0 alone, with every sample."""
    group = np.full((len(first), levels), -1, np.int32)
    count = np.zeros((len(first), levels), np.int32)
    group[:, 0] = first
    count[:, 0] = np.where(first >= 0, samples, 0)
    return group, count


@dataclass
class CryptomatteSamples:
    """What a frame keeps for Cryptomatte: each sample's visible triangle (H, W, S) int32
    (numbered as the triangle pass, -1 for background), each triangle's mesh and material,
    the names the scene gives them, the types asked for and the ranks to keep. ``asset_names``:
    each mesh's asset (Cycles' Crypto Asset: the object's top-level parent); a core scene has
    no hierarchy, so by default each mesh is its own asset."""
    triangles: np.ndarray
    mesh_of_triangle: np.ndarray
    material_of_triangle: np.ndarray
    mesh_names: tuple
    material_names: tuple
    types: tuple = tuple(TYPES)
    levels: int = 6
    asset_names: Optional[tuple] = None

    def layer(self, kind: str, names: Optional[Sequence[Optional[str]]] = None,
              levels: Optional[int] = None, type_name: Optional[str] = None) -> CryptomatteLayer:
        """The ``kind`` (a key of TYPES) layer. ``names``: one per mesh (object, asset) or material,
        None for one no matte holds (its samples count as background); by default the scene's
        Mesh.name / asset_names / Material.name. Samples whose names are equal count
        together, as the specification wants (instances of one object share its matte)."""
        if kind not in TYPES:
            raise ValueError(f"cryptomatte: unknown layer {kind!r}; known: {tuple(TYPES)}")
        by_mesh = kind in _BY_MESH
        if names is None:
            assets = self.mesh_names if self.asset_names is None else self.asset_names
            names = {"cryptomatte_object": self.mesh_names, "cryptomatte_asset": assets}.get(kind, self.material_names)
        names = tuple(names)
        entity = self.mesh_of_triangle if by_mesh else self.material_of_triangle
        unique = sorted({n for n in names if n is not None})
        index = {n: i for i, n in enumerate(unique)}
        of_entity = np.array([-1 if n is None else index[n] for n in names] + [-1], np.int32)
        # each triangle's group, and -1 last, which background samples (-1) index
        of_triangle = np.append(of_entity[entity] if len(entity) else np.zeros(0, np.int32), -1)
        levels = levels or self.levels
        H, W, S = self.triangles.shape
        flat = self.triangles.reshape(-1, S)
        table = np.array([float_bits(name_hash(n)) for n in unique] + [0], np.uint32).view(np.float32)
        # k / S rounded once, to float32's nearest (exact for S a power of two)
        fractions = (np.arange(S + 1) / S).astype(np.float32)
        # ranks past 0 stay (0, 0) but where a pixel shows two names: zeroed pages cost nothing
        ids = np.zeros((H * W, levels), np.float32)
        coverage = np.zeros((H * W, levels), np.float32)
        # a pixel whose samples all show one triangle shows one name, with all its samples
        first = np.take(of_triangle, flat[:, 0])
        ids[:, 0] = np.take(table, first)
        coverage[:, 0] = np.where(first >= 0, np.float32(1), np.float32(0))
        mixed = self.mixed_pixels()
        if len(mixed):
            g = np.take(of_triangle, flat[mixed])
            # two triangles of one object (or material) in a pixel: still one name
            two = ~(g[:, 1:] == g[:, :1]).all(axis=1)
            rows = mixed[two]
            group, count = _rank_rows(g[two], len(unique), levels)
            ids[rows], coverage[rows] = np.take(table, group), np.take(fractions, count)
        return CryptomatteLayer(type_name or TYPES[kind], ids.reshape(H, W, levels),
                                coverage.reshape(H, W, levels), tuple(unique))

    def mixed_pixels(self) -> np.ndarray:
        """Flat indices of the pixels whose samples show more than one triangle (found once)."""
        if "_mixed" not in self.__dict__:
            flat = self.triangles.reshape(-1, self.triangles.shape[2])
            self.__dict__["_mixed"] = np.flatnonzero((flat[:, 1:] != flat[:, :1]).any(axis=1))
        return self.__dict__["_mixed"]

    def layers(self) -> dict:
        """Every type asked for, with the scene's names: type name -> CryptomatteLayer (ranked once:
        the EXR, the .npz and the sidecar of one sample share them)."""
        if "_layers" not in self.__dict__:
            self.__dict__["_layers"] = {TYPES[kind]: self.layer(kind) for kind in self.types}
        return self.__dict__["_layers"]
