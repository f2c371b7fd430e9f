"""Procedural surface materials for the synthetic image datasets.

Every surface needs texture that SIFT can match across views at ground
sample distances of about 1-3 cm/px, seen from 2-5 m patches up to whole
buildings.  :func:`albedo` colours world points with

- hash-based 3D value noise on world coordinates (:func:`value_noise`),
  five octaves with feature sizes from 2 cm to 1 m (:data:`OCTAVE_CELLS`)
  and a 12 m "region" octave (in plan) that shifts colours between buildings;
- material structure: tile courses on pitched roofs, gravel speckle on
  flat roofs, stains on plaster, clumps in grass, leaf clusters in trees, a
  body colour per car, streaks and seams on metal.

The colour of a point depends only on (point, normal, material, seed, and the
optional footprint, anchor and ground period): the texture is the same in every
view, which is what multi-view matching needs.  With a ground period the level
ground's texture repeats with it in x and y (:func:`wrap_ground`), a trap for
matching like rows of identical fields.  Noise is evaluated in float32 on world
coordinates, exact to well under 0.1 mm within 1 km of the world origin
(the datasets' local ENU frame).

Contrast floor (checked by ``tests/test_imaging.py``): on a 1 m square of
each material sampled at 1 cm, the standard deviation of the luminance
(Rec. 601 weights of the albedo) inside 16 x 16 cm windows is at least
:data:`MIN_LOCAL_STD` in 95 % of the windows, for every material (measured
5th percentiles: 0.04 for a black car, 0.05 roof tiles, 0.06-0.09 the rest).

Speed: about 0.15 us per point with the default octaves (2 cm octave faded
out at footprints >= 2 cm), i.e. ~0.3 s for a 1600 x 1200 image.
"""

from __future__ import annotations

import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

MATERIALS = ("roof_tiles", "roof_flat", "plaster", "asphalt", "grass", "tree", "car", "metal")
ROOF_TILES, ROOF_FLAT, PLASTER, ASPHALT, GRASS, TREE, CAR, METAL = range(len(MATERIALS))

#: luminance std floor in 16 cm windows at 1 cm sampling (see the module docstring)
MIN_LOCAL_STD = 0.03
#: Rec. 601 luminance weights of RGB
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)

# --- noise -----------------------------------------------------------------
#: lattice spacing (m) of the detail octaves, coarse to fine (ratio ~2.7, so
#: the lattices do not line up as they would with a ratio of exactly 2)
OCTAVE_CELLS = (1.0, 0.37, 0.137, 0.051, 0.02)
#: lattice spacing (m) of the octave that varies colours between buildings
REGION_CELL = 12.0
#: lattice indices wrap with this period (cells) per axis: 1.3 km at 2 cm
LATTICE_PERIOD = 1 << 16
#: an octave is off for cells below footprint * FADE_START and fully on above
#: footprint * FADE_END (band limiting: no detail finer than the pixel)
FADE_START, FADE_END = 1.15, 2.0
#: points per work unit (keeps the noise temporaries in cache), and worker
#: threads (numpy releases the GIL; on the 2-vCPU dev box 1 and 2 measure the same)
CHUNK = 1 << 16
THREADS = max(1, min(4, os.cpu_count() or 1))

_TABLE_SALT = 0x5EED7AB1
_MIX_1 = np.uint32(0x7FEB352D)
_MIX_2 = np.uint32(0x846CA68B)
_MANTISSA_ONE = np.uint32(0x3F800000)  # float32 1.0: OR-ing 23 random bits gives [1, 2)
_OCTAVE_SALTS = tuple(np.uint32(s) for s in (0x9E3779B9, 0x85EBCA6B, 0xC2B2AE35, 0x27D4EB2F, 0x165667B1, 0xD3A2646C))
#: per-octave lattice offsets (cells) so that no two lattices share the origin
_OCTAVE_OFFSETS = ((0.13, 0.71, 0.37), (0.59, 0.23, 0.91), (0.31, 0.83, 0.47), (0.97, 0.41, 0.17), (0.67, 0.07, 0.53), (0.29, 0.61, 0.79))

# --- material structure ----------------------------------------------------
#: roof tiles: course spacing along the slope and tile width along the eave (m)
TILE_COURSE, TILE_WIDTH = 0.32, 0.24
#: softness (m) of the dark gaps between tiles when no footprint is given
GAP_SOFTNESS = 0.006
#: below this horizontal normal component a surface counts as level (no slope direction)
LEVEL_NXY = 0.05
#: cars get one body colour per cell of this size (m) in plan
CAR_CELL = 5.0
#: metal: standing seams every METAL_SEAM m along the slope-normal direction, streak width (m)
METAL_SEAM, METAL_STREAK = 0.48, 0.03

_rgb = functools.partial(np.array, dtype=np.float32)
ROOF_TILE_COLOURS = _rgb([[0.62, 0.28, 0.18], [0.52, 0.22, 0.15], [0.45, 0.31, 0.24], [0.30, 0.29, 0.31], [0.64, 0.40, 0.22]])
ROOF_FLAT_COLOURS = _rgb([[0.46, 0.45, 0.43], [0.33, 0.33, 0.35], [0.52, 0.49, 0.44]])
PLASTER_COLOURS = _rgb([[0.86, 0.82, 0.74], [0.84, 0.84, 0.82], [0.88, 0.78, 0.60], [0.80, 0.72, 0.68], [0.76, 0.80, 0.78]])
ASPHALT_COLOURS = _rgb([[0.20, 0.20, 0.21], [0.26, 0.25, 0.24]])
GRASS_COLOURS = _rgb([[0.22, 0.40, 0.12], [0.30, 0.46, 0.16], [0.26, 0.36, 0.13]])
GRASS_DRY = _rgb([0.50, 0.46, 0.24])
TREE_DARK = _rgb([[0.05, 0.11, 0.05], [0.07, 0.10, 0.04]])
TREE_LIGHT = _rgb([[0.24, 0.38, 0.14], [0.32, 0.40, 0.16]])
CAR_COLOURS = _rgb([
    [0.72, 0.08, 0.06], [0.08, 0.18, 0.62], [0.88, 0.88, 0.86], [0.07, 0.07, 0.08],
    [0.62, 0.63, 0.66], [0.86, 0.70, 0.08], [0.10, 0.42, 0.16], [0.90, 0.42, 0.06],
])
PEBBLE_TINT = _rgb([1.0, 0.8, 0.5])
STAIN_TINT = _rgb([0.0, 0.2, 0.6])
METAL_COLOURS = _rgb([[0.60, 0.62, 0.64], [0.46, 0.48, 0.52], [0.55, 0.50, 0.46]])


@functools.lru_cache(maxsize=16)
def _tables(seed: int) -> np.ndarray:
    """(3, LATTICE_PERIOD) uint32 random words per axis (tabulation hashing)."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, _TABLE_SALT])
    return rng.integers(0, 1 << 32, size=(3, LATTICE_PERIOD), dtype=np.uint32)


def _mix(k: np.ndarray) -> np.ndarray:
    """Avalanche uint32 words in place (multiply / xor-shift); returns ``k``."""
    np.multiply(k, _MIX_1, out=k)
    np.bitwise_xor(k, k >> np.uint32(15), out=k)
    np.multiply(k, _MIX_2, out=k)
    np.bitwise_xor(k, k >> np.uint32(13), out=k)
    return k


def _unit(k: np.ndarray) -> np.ndarray:
    """uint32 words -> float32 in [1, 2) from their top 23 bits."""
    return ((k >> np.uint32(9)) | _MANTISSA_ONE).view(np.float32)


def hash_unit(seed: int, *coords) -> np.ndarray:
    """Hash integer lattice coordinates (arrays of one shape, or ints) to float32 in [0, 1)."""
    t = _tables(seed)
    shape = np.broadcast_shapes(*(np.shape(c) for c in coords))
    k = np.full(shape, _TABLE_SALT, dtype=np.uint32)
    for axis, c in enumerate(coords):
        i = np.asarray(c).astype(np.int32) & (LATTICE_PERIOD - 1)
        k ^= np.take(t[axis % 3], i)
        _mix(k)
    return _unit(k) - np.float32(1.0)


class _Workspace:
    """Scratch buffers of one thread for :func:`_noise_into` (no allocation per
    octave: fresh temporaries of this size cost page faults on every call)."""

    def __init__(self, size: int):
        self.size = size
        self.f = np.empty((5, size), dtype=np.float32)  # 3 weights, coordinate, floor
        self.i = np.empty(size, dtype=np.int32)
        self.u = np.empty((18, size), dtype=np.uint32)  # 3 lo, 3 hi, 4 xy, 8 corners


_local = threading.local()


def _workspace(size: int) -> _Workspace:
    ws = getattr(_local, "ws", None)
    if ws is None or ws.size < size:
        ws = _local.ws = _Workspace(max(size, CHUNK))
    return ws


def _noise_into(
    out: np.ndarray, points_t: np.ndarray, cell: float, seed: int, octave: int, ws: _Workspace, dims: int = 3
) -> np.ndarray:
    """Value noise of ``points_t`` (3, k) float32 into ``out`` (k,) float32; see
    :func:`value_noise`.  ``dims=2``: noise of (x, y) only (half the cost)."""
    t = _tables(seed)
    k = points_t.shape[1]
    inv = np.float32(1.0 / cell)
    offset = _OCTAVE_OFFSETS[octave % len(_OCTAVE_OFFSETS)]
    mask = LATTICE_PERIOD - 1
    q, fl, idx = ws.f[3, :k], ws.f[4, :k], ws.i[:k]
    w = ws.f[:3, :k]
    lo, hi = ws.u[0:3, :k], ws.u[3:6, :k]
    for a in range(dims):
        np.multiply(points_t[a], inv, out=q)
        q += np.float32(offset[a])
        np.floor(q, out=fl)
        np.copyto(idx, fl, casting="unsafe")
        q -= fl
        # smoothstep q^2 (3 - 2 q)
        np.multiply(q, np.float32(-2.0), out=w[a])
        w[a] += np.float32(3.0)
        w[a] *= q
        w[a] *= q
        idx &= mask
        np.take(t[a], idx, out=lo[a], mode="clip")
        idx += 1
        idx &= mask
        np.take(t[a], idx, out=hi[a], mode="clip")
    salt = _OCTAVE_SALTS[octave % len(_OCTAVE_SALTS)]
    xy = ws.u[6:10, :k]
    for j, (x, y) in enumerate(((lo[0], lo[1]), (hi[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1]))):
        np.bitwise_xor(x, y, out=xy[j])
        xy[j] ^= salt
    corners = ws.u[10:18, :k]
    value = corners.view(np.float32)
    for layer, z in enumerate((lo[2], hi[2]) if dims == 3 else (None,)):
        for j in range(4):
            h = corners[4 * layer + j]
            if z is None:
                np.copyto(h, xy[j])
            else:
                np.bitwise_xor(xy[j], z, out=h)
            # one odd multiply: its top bits depend non-linearly on every input
            # bit (breaking the xor structure of tabulation hashing); keep the
            # top 23 bits as the mantissa of a float in [1, 2)
            h *= _MIX_1
            h >>= np.uint32(9)
            h |= _MANTISSA_ONE
        a, b, c, d = value[4 * layer : 4 * layer + 4]
        b -= a
        b *= w[0]
        a += b  # a + wx (b - a)
        d -= c
        d *= w[0]
        c += d
        c -= a
        c *= w[1]
        a += c  # bilinear value of the layer
    v0, v1 = value[0], value[4]
    if dims == 3:
        v1 -= v0
        v1 *= w[2]
        v0 += v1
    np.subtract(v0, np.float32(1.0), out=out)
    return out


def value_noise(points: np.ndarray, cell: float, seed: int, octave: int = 0, dims: int = 3) -> np.ndarray:
    """Smooth 3D value noise on a cubic lattice of spacing ``cell`` (m).

    points : (k, 3) float world coordinates (evaluated in float32)
    octave : selects the lattice offset and hash salt (decorrelates octaves)
    dims   : 2 for noise of (x, y) only
    Returns (k,) float32 in [0, 1), mean 0.5, std about 0.18 (0.21 in 2D): lattice values
    are hashes of the integer cell corners (tabulation hashing + an odd
    multiply), blended with smoothstep weights.
    """
    points_t = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3).T)
    k = points_t.shape[1]
    out = np.empty(k, dtype=np.float32)
    ws = _workspace(min(k, CHUNK))
    for start in range(0, k, CHUNK):
        sl = slice(start, min(start + CHUNK, k))
        _noise_into(out[sl], points_t[:, sl], cell, seed, octave, ws, dims)
    return out


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _lerp(a, b, t):
    """a, b : (3,) colours or (3, k); t : (k,) -> (3, k)."""
    a = a[:, None] if a.ndim == 1 else a
    b = b[:, None] if b.ndim == 1 else b
    return a + (b - a) * t


@functools.lru_cache(maxsize=256)
def _picks(seed: int, salt: int, n: int, count: int = 2) -> tuple[int, ...]:
    """``count`` distinct indices below ``n`` drawn from (seed, salt)."""
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, salt])
    return tuple(int(i) for i in rng.choice(n, size=count, replace=n < count))


def _palette(colours: np.ndarray, seed: int, salt: int, region: np.ndarray) -> np.ndarray:
    """(3, k): blend of two palette colours picked by the seed, by the region noise."""
    a, b = _picks(seed, salt, len(colours))
    return _lerp(colours[a], colours[b], _smoothstep(0.3, 0.7, region))


def _slope_frame(p: np.ndarray, n: np.ndarray):
    """Plane coordinates of points on (roof) faces.

    p, n : (3, k) float32 points and unit normals
    Returns ``s`` (k,) metres down the slope and ``u`` (k,) metres along the
    eave (level direction), both measured in the face's plane.  Level faces
    (horizontal normal component below :data:`LEVEL_NXY`) use s = x, u = y.
    """
    up = np.where(n[2] < 0, np.float32(-1.0), np.float32(1.0))
    nx, ny, nz = n[0] * up, n[1] * up, n[2] * up
    nxy = np.hypot(nx, ny)
    level = nxy < LEVEL_NXY
    safe = np.where(level, np.float32(1.0), nxy)
    ax = np.where(level, np.float32(1.0), nx / safe)
    ay = np.where(level, np.float32(0.0), ny / safe)
    u = ax * p[1] - ay * p[0]
    s = (ax * p[0] + ay * p[1]) * np.where(level, np.float32(1.0), nz) - np.where(level, np.float32(0.0), nxy) * p[2]
    return s, u


def _gap(frac: np.ndarray, size: float, width) -> np.ndarray:
    """1 inside a tile, falling to 0 on its borders over ``width`` (m); frac in [0, 1)."""
    edge = np.minimum(frac, 1.0 - frac) * np.float32(size)
    return _smoothstep(0.0, width, edge)


# Material shaders: p, n (3, k) float32; c (octaves, k) centred noise (about
# +-0.3, band-limited); region (k,) in [0, 1); soft: gap softness (m), scalar
# or (k,); anchor: None or (3, k) object centroids (cars).  Each returns
# (3, k) RGB (clipped to [0, 1] by the caller).


def _roof_tiles(p, n, c, region, seed, soft, anchor):
    base = _palette(ROOF_TILE_COLOURS, seed, 1, region)
    s, u = _slope_frame(p, n)
    s /= np.float32(TILE_COURSE)
    row = np.floor(s)
    fs = s - row
    uu = u / np.float32(TILE_WIDTH) + np.float32(0.5) * (row.astype(np.int32) & 1).astype(np.float32)  # staggered
    col = np.floor(uu)
    fu = uu - col
    jitter = hash_unit(seed, row, col, 17)
    tone = hash_unit(seed, row, col, 29) - 0.5
    light = (0.78 + 0.44 * jitter) * (0.62 + 0.38 * _smoothstep(0.0, 0.3, fs))  # shadow of the course above
    light *= 0.88 + 0.12 * (1.0 - (2.0 * fu - 1.0) ** 2)  # rounded tile
    light *= 0.35 + 0.65 * _gap(fs, TILE_COURSE, soft) * (0.55 + 0.45 * _gap(fu, TILE_WIDTH, soft))
    light *= 1.0 + 0.9 * c[4] + 0.7 * c[3] + 0.5 * c[1] + 0.5 * c[0]
    rgb = base * light
    rgb[0] += 0.06 * tone
    rgb[1] += 0.04 * tone + 0.05 * np.clip(c[0] + c[2], 0.0, None)  # moss
    return rgb


def _roof_flat(p, n, c, region, seed, soft, anchor):
    base = _palette(ROOF_FLAT_COLOURS, seed, 2, region)
    light = 1.0 + 1.6 * (c[4] + 0.7 * c[3]) + 0.8 * c[2] + 0.6 * c[1] + 0.5 * c[0]  # gravel
    light *= 1.0 - 0.35 * _smoothstep(0.02, 0.12, c[0] + 0.6 * c[1])  # bitumen patches
    return base * light + PEBBLE_TINT[:, None] * (0.05 * c[3])


def _plaster(p, n, c, region, seed, soft, anchor):
    base = _palette(PLASTER_COLOURS, seed, 3, region)
    light = 1.0 + 0.55 * c[4] + 0.55 * c[3] + 0.35 * c[2]  # roughcast
    stain = _smoothstep(0.0, 0.15, c[0] + 0.6 * c[1])
    light *= 1.0 - 0.22 * stain
    return base * light - STAIN_TINT[:, None] * (0.03 * stain)


def _asphalt(p, n, c, region, seed, soft, anchor):
    base = _palette(ASPHALT_COLOURS, seed, 4, region)
    light = 1.0 + 1.3 * c[4] + 0.9 * c[3] + 0.6 * c[2] + 0.5 * c[1]
    light += 0.9 * _smoothstep(0.12, 0.22, c[4])  # light aggregate
    light *= 1.0 - 0.25 * _smoothstep(0.05, 0.2, c[0])  # patches and repairs
    return base * light


def _grass(p, n, c, region, seed, soft, anchor):
    base = _palette(GRASS_COLOURS, seed, 5, region)
    dry = _smoothstep(0.05, 0.22, c[0] + 0.5 * c[1])
    base = _lerp(base, GRASS_DRY, 0.7 * dry)
    return base * (1.0 + 1.2 * c[4] + 1.1 * c[3] + 0.9 * c[2] + 0.4 * c[1])  # clumps and blades


def _tree(p, n, c, region, seed, soft, anchor):
    pick = _picks(seed, 6, 2)
    leaves = _smoothstep(-0.08, 0.1, c[3] + 0.8 * c[2] + 0.6 * c[4])  # clusters and gaps
    hue = _smoothstep(0.3, 0.7, region)
    dark = _lerp(TREE_DARK[pick[0]], TREE_DARK[1 - pick[0]], hue)
    lit = _lerp(TREE_LIGHT[pick[1]], TREE_LIGHT[1 - pick[1]], hue)
    return (dark + (lit - dark) * leaves) * (1.0 + 0.6 * c[4] + 0.4 * c[1])


def _car(p, n, c, region, seed, soft, anchor):
    where = p if anchor is None else anchor  # the car's centroid when known: one colour per car
    cx = np.floor(where[0] / np.float32(CAR_CELL))
    cy = np.floor(where[1] / np.float32(CAR_CELL))
    pick = np.minimum((hash_unit(seed, cx, cy, 41) * len(CAR_COLOURS)).astype(np.int32), len(CAR_COLOURS) - 1)
    body = np.take(CAR_COLOURS.T, pick, axis=1)
    # multiplicative grain for light bodies, additive for dark ones
    return body * (1.0 + 0.5 * c[3] + 0.4 * c[4] + 0.4 * c[2]) + (0.25 * c[4] + 0.2 * c[3] + 0.12 * c[2])


def _metal(p, n, c, region, seed, soft, anchor):
    base = _palette(METAL_COLOURS, seed, 8, region)
    _, u = _slope_frame(p, n)
    column = u / np.float32(METAL_STREAK)
    i = np.floor(column)
    f = column - i
    a = hash_unit(seed, i, 53)
    b = hash_unit(seed, i + 1, 53)
    streak = a + (b - a) * (f * f * (3.0 - 2.0 * f)) - 0.5  # 1D value noise across the slope
    seam = u / np.float32(METAL_SEAM)
    seam -= np.floor(seam)
    light = (1.0 + 0.7 * streak * (1.0 + 2.0 * c[1])) * (0.55 + 0.45 * _gap(seam, METAL_SEAM, 2.0 * soft))
    light *= 1.0 + 0.6 * c[4] + 0.5 * c[3] + 0.4 * c[0]
    rgb = base * light
    rgb[0] += 0.12 * np.clip(c[0] + c[2] - 0.1, 0.0, None)  # rust
    return rgb


_SHADERS = (_roof_tiles, _roof_flat, _plaster, _asphalt, _grass, _tree, _car, _metal)


def _octave_weights(footprint: np.ndarray | None, cell: float) -> np.ndarray | float:
    """Band-limiting weight of an octave of lattice ``cell`` per point (1 when no footprint)."""
    if footprint is None:
        return 1.0
    ratio = np.float32(cell) / np.maximum(footprint, np.float32(1e-9))
    return np.clip((ratio - np.float32(FADE_START)) / np.float32(FADE_END - FADE_START), 0.0, 1.0)


def _albedo_chunk(material, points_t, normals_t, footprint, anchor_t, seed, out):
    """Colour one chunk into ``out`` (3, k) float32; points_t, normals_t, anchor_t (3, k) float32."""
    k = points_t.shape[1]
    ws = _workspace(k)
    c = np.empty((len(OCTAVE_CELLS), k), dtype=np.float32)
    for o, cell in enumerate(OCTAVE_CELLS):
        w = _octave_weights(footprint, cell)
        if np.max(w) <= 0.0:  # skipping changes nothing: the octave's weight is 0 everywhere
            c[o] = 0.0
            continue
        _noise_into(c[o], points_t, cell, seed, o, ws)
        c[o] -= np.float32(0.5)
        c[o] *= w
    region = _noise_into(np.empty(k, np.float32), points_t, REGION_CELL, seed, len(OCTAVE_CELLS), ws, dims=2)
    soft = np.float32(GAP_SOFTNESS) if footprint is None else np.maximum(footprint, np.float32(GAP_SOFTNESS))
    present = np.flatnonzero(np.bincount(material, minlength=len(MATERIALS)))
    if len(present) == 1:  # the usual case: a run of pixels on one surface
        out[:] = _SHADERS[present[0]](points_t, normals_t, c, region, seed, soft, anchor_t)
    else:
        for m in present:
            sel = np.flatnonzero(material == m)
            sub_soft = soft if np.ndim(soft) == 0 else np.take(soft, sel)
            rgb = _SHADERS[m](
                np.take(points_t, sel, axis=1), np.take(normals_t, sel, axis=1), np.take(c, sel, axis=1),
                np.take(region, sel), seed, sub_soft, None if anchor_t is None else np.take(anchor_t, sel, axis=1),
            )
            out[:, sel] = rgb
    np.clip(out, 0.0, 1.0, out=out)


def wrap_ground(points_t: np.ndarray, normals_t: np.ndarray, period: float) -> np.ndarray:
    """Points (3, k) float32 with the x, y of those on the level ground (z = 0, as
    :func:`paint_markers` tells it) taken modulo ``period`` (m): the ground's
    texture then repeats every ``period`` in x and y.  A new array; ``period``
    <= 0 returns ``points_t`` itself."""
    if not period or period <= 0:
        return points_t
    ground = np.flatnonzero((np.abs(points_t[2]) < MARKER_GROUND_Z) & (np.abs(normals_t[2]) > MARKER_LEVEL_NZ))
    out = points_t.copy()
    if len(ground):
        p = np.float64(period)
        for a in (0, 1):
            out[a, ground] = np.mod(np.take(points_t[a], ground).astype(np.float64), p).astype(np.float32)
    return out


def albedo_planar(material, points_t, normals_t, seed: int, footprint=None, anchor_t=None,
                  ground_period: float = 0.0) -> np.ndarray:
    """:func:`albedo` on channel-first arrays: points_t, normals_t, anchor_t (3, k) -> (3, k) float32."""
    material = np.asarray(material).reshape(-1)
    points_t = np.ascontiguousarray(points_t, dtype=np.float32)
    normals_t = np.ascontiguousarray(normals_t, dtype=np.float32)
    k = len(material)
    if points_t.shape != (3, k) or normals_t.shape != (3, k):
        raise ValueError(f"points and normals must be (3, {k}) here, got {points_t.shape} and {normals_t.shape}")
    if k and (material.min() < 0 or material.max() >= len(MATERIALS)):
        raise ValueError(f"material ids must lie in 0..{len(MATERIALS) - 1}")
    if footprint is not None:
        footprint = np.asarray(footprint, dtype=np.float32).reshape(-1)
        if len(footprint) != k:
            raise ValueError(f"footprint has {len(footprint)} entries for {k} points")
    if anchor_t is not None:
        anchor_t = np.ascontiguousarray(anchor_t, dtype=np.float32)
        if anchor_t.shape != (3, k):
            raise ValueError(f"anchor must be (3, {k}) here, got {anchor_t.shape}")
    material = material.astype(np.intp, copy=False)
    seed = int(seed)
    points_t = wrap_ground(points_t, normals_t, float(ground_period))
    out = np.empty((3, k), dtype=np.float32)

    def work(start):
        sl = slice(start, min(start + CHUNK, k))
        fp = None if footprint is None else footprint[sl]
        anchor = None if anchor_t is None else anchor_t[:, sl]
        _albedo_chunk(material[sl], points_t[:, sl], normals_t[:, sl], fp, anchor, seed, out[:, sl])

    starts = range(0, k, CHUNK)
    if THREADS > 1 and k > CHUNK:
        list(_pool().map(work, starts))
    else:
        for start in starts:
            work(start)
    return out


@functools.lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    """Worker threads shared by all calls (their scratch buffers persist)."""
    return ThreadPoolExecutor(THREADS, thread_name_prefix="rooftops-texture")


def albedo(material, points, normals, seed: int, footprint=None, anchor=None, ground_period: float = 0.0) -> np.ndarray:
    """Surface colour of world points.

    material  : (k,) int index into :data:`MATERIALS`
    points    : (k, 3) float world coordinates (m, z up; evaluated in float32,
                so keep them within a few km of the origin)
    normals   : (k, 3) float unit surface normals (either orientation)
    seed      : scene seed; changes every noise lattice and the palette picks
    footprint : optional (k,) float size (m) of the pixel's footprint on the
                surface; noise octaves and tile gaps finer than it are faded
                out (band limiting against aliasing).  None: full detail.
    anchor    : optional (k, 3) float centroid of the object each point lies on;
                cars take their body colour from it (one colour per car).
                None: from the point's own coarse cell (:data:`CAR_CELL`),
                which may split a car at a cell border.
    ground_period : > 0: the level ground's texture (z = 0, whatever its
                material) repeats with this period (m) in x and y (its points'
                x, y are wrapped before the noise, :func:`wrap_ground`), like
                rows of identical fields or car parks; 0: no repetition.

    Returns (k, 3) float32 RGB albedo in [0, 1], a deterministic function of
    the inputs, point by point (independent of chunking and thread count).
    """
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float32).reshape(-1, 3)
    if len(points) != len(normals):
        raise ValueError(f"points and normals differ in length: {len(points)}, {len(normals)}")
    anchor_t = None if anchor is None else np.asarray(anchor, dtype=np.float32).reshape(-1, 3).T
    return np.ascontiguousarray(albedo_planar(material, points.T, normals.T, seed, footprint, anchor_t, ground_period).T)


#: albedo of the black and the white squares of a ground marker (matt paint)
MARKER_BLACK, MARKER_WHITE = np.float32(0.04), np.float32(0.92)
#: a point belongs to the ground (where markers are painted) when its height is below
#: this (m) and its normal's z component above MARKER_LEVEL_NZ
MARKER_GROUND_Z, MARKER_LEVEL_NZ = 0.02, 0.99


def paint_markers(colour: np.ndarray, points_t: np.ndarray, normals_t: np.ndarray, footprint, centres, size: float) -> np.ndarray:
    """Paint ground-control markers into albedo, in place: 2 x 2 black-and-white
    checkerboards of side ``size`` (m), axis-aligned, on the level ground (z = 0).

    colour    : (3, k) float32 albedo (modified and returned)
    points_t  : (3, k) float32 world points; normals_t (3, k) unit normals (camera side)
    footprint : (k,) pixel footprint on the surface (m) or None (sharp edges)
    centres   : (m, 2) marker centres (x, y) in metres: the checkerboard's
                middle corner, where the quadrants meet (the north-east and
                south-west quadrants are white)

    The squares are box-filtered over the footprint (anti-aliased, like the
    rest of the texture), so a marker's centre is sharp at any scale.
    """
    centres = np.asarray(centres, dtype=np.float32).reshape(-1, 2)
    if not len(centres) or not points_t.shape[1]:
        return colour
    h = np.float32(0.5 * size)
    ground = np.flatnonzero((np.abs(points_t[2]) < MARKER_GROUND_Z) & (normals_t[2] > MARKER_LEVEL_NZ))
    if not len(ground):
        return colour
    x, y = np.take(points_t[0], ground), np.take(points_t[1], ground)
    f = np.full(len(ground), np.float32(1e-4)) if footprint is None else np.maximum(np.take(footprint, ground), np.float32(1e-4))
    for cx, cy in centres:
        near = np.flatnonzero((np.abs(x - cx) < h + f) & (np.abs(y - cy) < h + f))
        if not len(near):
            continue
        dx, dy, fn = np.take(x, near) - cx, np.take(y, near) - cy, np.take(f, near)
        cover = np.clip((h - np.abs(dx)) / fn + 0.5, 0.0, 1.0) * np.clip((h - np.abs(dy)) / fn + 0.5, 0.0, 1.0)
        white = 0.5 + 0.5 * np.clip(2.0 * dx / fn, -1.0, 1.0) * np.clip(2.0 * dy / fn, -1.0, 1.0)
        paint = MARKER_BLACK + (MARKER_WHITE - MARKER_BLACK) * white
        at = ground[near]
        for a in range(3):
            c = np.take(colour[a], at)
            colour[a, at] = c + (paint - c) * cover
    return colour


def luminance(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) RGB -> (...) Rec. 601 luminance."""
    return np.asarray(rgb, dtype=np.float32) @ LUMA
