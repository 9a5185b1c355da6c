"""Physical validity of every candidate pose at once.

For a grid of translations, collision of one orientation over every position is a correlation of
occupancy lattices (the moved object's solid vs the background's), so FFT correlations check the
whole grid at once (``check_grid``), or, usually cheaper and exact, ORs of bit-packed lattice columns
evaluated at the candidates only; support is an OR of bit-packed background columns. The lattice spacing is chosen
per axis to divide the grid spacing, so candidate positions fall exactly on lattice points and no
interpolation of counts is needed. ``check_poses`` is the per-point distance-field fallback for
arbitrary poses.

Definitions (shared by both paths and the exact mesh check in :mod:`.exact`):
- colliding: some point of the moved object lies deeper than ``collision_tolerance`` inside the
  background (support + every other object, distractors included: they are physically there);
- the moved object is its solid (observed points plus its field's zero level set, see
  :func:`.poses.solid_points`): the lowest point and extents are the solid's;
- supported: some point within ``support_band`` of the object's lowest point has background
  within ``support_gap`` below it (or rests inside it, within the collision tolerance);
- stable: still supported when shifted by ``stability_shift`` in +x, -x, +y and -y;
- inside: the moved object's x-y bounding box lies in the workspace.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as sfft

from dream2real.imagination.config import ImagineConfig
from dream2real.imagination.poses import CandidateGrid, solid_points
from dream2real.perception.model import FAR, ObjectModel, SceneModel, VoxelField
from dream2real.utils.progress import progress


@dataclass
class ValidityResult:
    valid: np.ndarray  # (X, Y, Z, O) bool
    colliding: np.ndarray
    unsupported: np.ndarray
    unstable: np.ndarray
    outside: np.ndarray
    voxel: tuple[float, float, float]
    lattice_shape: tuple[int, int, int]
    seconds: dict[str, float] = field(default_factory=dict)
    effective: dict[str, object] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        return {"sampled": int(self.valid.size), "valid": int(self.valid.sum()),
                "colliding": int(self.colliding.sum()), "unsupported": int(self.unsupported.sum()),
                "unstable": int((self.unstable & ~self.unsupported).sum()), "outside": int(self.outside.sum())}

    def why_none(self) -> str:
        """The dominant reason when no pose is valid."""
        n = self.valid.size
        parts = [(int(self.colliding.sum()), "collide with the scene"),
                 (int(self.unsupported.sum()), "have nothing within the support gap below them"),
                 (int((self.unstable & ~self.unsupported).sum()), "are unstable (unsupported after a small shift)"),
                 (int(self.outside.sum()), "stick out of the workspace")]
        parts.sort(key=lambda p: -p[0])
        if parts[0][0] == n:
            return f"all {n} candidate poses {parts[0][1]}"
        return "; ".join(f"{c} of {n} {what}" for c, what in parts if c)


def _lin_axis(values: np.ndarray, origin: float, vs: float, coords: np.ndarray, axis: int
              ) -> tuple[np.ndarray, slice]:
    """Linear interpolation of ``values`` along one axis at ``coords`` (sorted); returns (array, covered)."""
    n = values.shape[axis]
    g = (coords - origin) / vs
    inside = np.nonzero((g >= 0) & (g <= n - 1))[0]
    if not len(inside):
        return values.take([], axis=axis), slice(0, 0)
    sl = slice(int(inside[0]), int(inside[-1]) + 1)
    g = g[sl]
    i0 = np.clip(np.floor(g).astype(np.int64), 0, max(n - 2, 0))
    f = (g - i0).astype(np.float32)
    if n == 1:
        return values.take(np.zeros(len(g), np.int64), axis=axis), sl
    shape = [1, 1, 1]
    shape[axis] = len(g)
    f = f.reshape(shape)
    if np.result_type(values.dtype, f.dtype) != values.dtype:
        return values.take(i0, axis=axis) * (1 - f) + values.take(i0 + 1, axis=axis) * f, sl
    # in place: the same operations as v0 * (1 - f) + v1 * f, with two temporaries instead of five
    out = values.take(i0, axis=axis)
    out *= 1 - f
    hi = values.take(i0 + 1, axis=axis)
    hi *= f
    out += hi
    return out, sl


def _resample_block(fld: VoxelField, coords: list[np.ndarray]) -> tuple[np.ndarray, tuple[slice, ...]] | None:
    """Trilinear samples of a field on the part of the lattice ``coords`` it covers (separable: fast)."""
    vals = fld.values
    sls = []
    for axis in range(3):
        vals, sl = _lin_axis(vals, float(fld.origin[axis]), fld.voxel_size, coords[axis], axis)
        sls.append(sl)
        if vals.shape[axis] == 0:
            return None
    return vals, tuple(sls)


def resample_field(fld: VoxelField, coords: list[np.ndarray]) -> np.ndarray:
    """Trilinear samples of a field on the axis-aligned lattice ``coords``; FAR outside the field."""
    out = np.full(tuple(len(c) for c in coords), FAR, np.float32)
    blk = _resample_block(fld, coords)
    if blk is not None:
        out[blk[1]] = blk[0]
    return out


def sample_union(fields: list[VoxelField], coords: list[np.ndarray]) -> np.ndarray:
    """Signed distance of the union of fields: each field only touches the sub-block it covers."""
    out = np.full(tuple(len(c) for c in coords), FAR, np.float32)
    for f in fields:
        blk = _resample_block(f, coords)
        if blk is not None:
            np.minimum(out[blk[1]], blk[0], out=out[blk[1]])
    return out


def _signed_perm(R: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    Ri = np.rint(R)
    if not np.allclose(R, Ri, atol=1e-6) or not np.all(np.abs(Ri).sum(1) == 1):
        return None
    return np.abs(Ri).argmax(1), Ri[np.arange(3), np.abs(Ri).argmax(1)]


def rotated_solid(obj: ObjectModel, R: np.ndarray, coords: list[np.ndarray]) -> np.ndarray:
    """Signed distance of ``obj`` rotated by R about its centroid, on an object-frame lattice."""
    assert obj.sdf is not None
    c = obj.centroid.astype(np.float64)
    # object-frame point x' = R^T y; for a signed permutation each original axis reads one lattice axis
    sp = _signed_perm(R.T)
    if sp is not None:
        perm, signs = sp
        orig_coords = [c[a] + signs[a] * coords[perm[a]] for a in range(3)]
        # resample needs ascending coordinates: flip negative axes after sampling
        asc = [oc if signs[a] > 0 else oc[::-1] for a, oc in enumerate(orig_coords)]
        arr = resample_field(obj.sdf, asc)
        for a in range(3):
            if signs[a] < 0:
                arr = np.flip(arr, axis=a)
        # arr axis a holds lattice axis perm[a]: put lattice axis b at position b
        return np.ascontiguousarray(np.transpose(arr, axes=np.argsort(perm)))
    grid = np.stack(np.meshgrid(*coords, indexing="ij"), -1).reshape(-1, 3)
    return obj.sdf.query(grid @ R + c).reshape(tuple(len(a) for a in coords))


def _axis_voxel(spacing: float | None, target: float) -> tuple[float, int]:
    if spacing is None or spacing <= 0:
        return target, 0
    r = max(1, int(round(spacing / target)))  # lattice steps per grid step: spacing within ~[0.7, 1.4] x target
    return spacing / r, r


def background_fields(model: SceneModel, movable_id: int) -> list[VoxelField]:
    return [o.sdf for o in [model.support, *model.objects] if o.id != movable_id and o.sdf is not None]


def background_union(model: SceneModel, movable_id: int) -> VoxelField | None:
    """The union of the background's fields, computed once per scene model and movable (scoring, refinement and
    settling all query it; building it takes seconds in a furnished scene)."""
    from dream2real.perception.model import union_fields

    cache = model.__dict__.setdefault("_background_union", {})
    if movable_id not in cache:
        fields = background_fields(model, movable_id)
        cache[movable_id] = union_fields(fields) if fields else None
    return cache[movable_id]


# Collision classes of the moved object's solid voxels, by their depth d inside its own surface (``a`` = the mean
# voxel): a voxel at d < a counts as a/2 deep, a deeper one as 1.25 a (see ``check_grid``).
_NEAR_DEPTH = 0.5
_DEEP_DEPTH = 1.25


def _kernel_box(lo: np.ndarray, hi: np.ndarray, low: float, v: tuple[float, float, float]
                ) -> tuple[tuple[float, float], tuple[int, int, int]]:
    """x-y start (object frame) and size of an orientation's kernel; layer 0 lies half a layer above its lowest
    point, so a flat bottom's voxels sit exactly half a layer inside it."""
    vx, vy, vz = v
    sx, sy = math.floor(lo[0] / vx + 1e-9) * vx, math.floor(lo[1] / vy + 1e-9) * vy
    return (sx, sy), (int(math.floor((hi[0] - sx) / vx + 1e-9)) + 2, int(math.floor((hi[1] - sy) / vy + 1e-9)) + 2,
                      max(1, int(math.floor((hi[2] - low - 0.5 * vz) / vz + 1e-9)) + 1))


@dataclass
class _Kernel:
    near: np.ndarray  # (kx, ky, kz) bool: solid voxels less than ``a`` inside the object's surface
    deep: np.ndarray  # (kx, ky, kz) bool: the deeper solid voxels
    runs: dict[tuple[int, int], np.ndarray]  # (first, last layer) -> (n, 2) x-y indices of bottom columns


def _kernel_lattice(lo: np.ndarray, hi: np.ndarray, low: float, v: tuple[float, float, float]
                    ) -> tuple[np.ndarray, tuple[int, int, int], list[np.ndarray]]:
    """Start, shape and axes of the lattice an orientation's kernel is sampled on: ``_kernel_box`` plus one extra
    layer below the object (the bottom's zero crossing)."""
    (sx, sy), n = _kernel_box(lo, hi, low, v)
    start = np.array([sx, sy, low - 0.5 * v[2]])
    n1 = (n[0], n[1], n[2] + 1)
    return start, n1, [start[d] + v[d] * np.arange(n1[d]) for d in range(3)]


def _kernels(obj: ObjectModel, grid: CandidateGrid, v: tuple[float, float, float], a: float, band: float
             ) -> list[_Kernel]:
    """``_object_kernel`` of every orientation of the grid; the rotations that are not signed permutations have
    their field sampled in one batched query (per-call overhead dominated when done one by one)."""
    O = len(grid.rotations)
    sds: list[np.ndarray | None] = [None] * O
    if obj.sdf is not None:
        c = obj.centroid.astype(np.float64)
        todo = [o for o in range(O) if _signed_perm(grid.rotations[o].T) is None]
        while todo:
            batch, pts, shapes = [], [], []
            while todo and sum(len(p) for p in pts) < 2_000_000:  # bounded memory for big kernels
                o = todo.pop(0)
                _, n1, coords = _kernel_lattice(grid.ext_lo[o], grid.ext_hi[o], grid.low[o], v)
                lat = np.stack(np.meshgrid(*coords, indexing="ij"), -1).reshape(-1, 3)
                batch.append(o)
                pts.append(lat @ grid.rotations[o] + c)  # as rotated_solid
                shapes.append(n1)
            vals = obj.sdf.query(np.concatenate(pts))
            for o, part, n1 in zip(batch, np.split(vals, np.cumsum([len(p) for p in pts])[:-1]), shapes,
                                   strict=True):
                sds[o] = part.reshape(n1)
    return [_object_kernel(obj, grid.rotations[o], grid.ext_lo[o], grid.ext_hi[o], grid.low[o], v, a, band, sds[o])
            for o in range(O)]


def _object_kernel(obj: ObjectModel, R: np.ndarray, lo: np.ndarray, hi: np.ndarray, low: float,
                   v: tuple[float, float, float], a: float, band: float, sd: np.ndarray | None = None) -> _Kernel:
    """Collision classes and bottom runs of ``obj`` rotated by R, on the kernel lattice of ``_kernel_box``
    (``sd``: the rotated field already sampled on it, by ``_kernels``)."""
    vz = v[2]
    start, n1, coords = _kernel_lattice(lo, hi, low, v)
    if sd is None:
        sd = rotated_solid(obj, R, coords) if obj.sdf is not None else np.full(n1, FAR, np.float32)
    if not (sd[:, :, 1:] < 0).any():  # no field or thinner than the lattice: voxelise the surface points instead
        q = (obj.points - obj.centroid) @ R.T
        idx = np.floor((q - start) / np.array(v) + 0.5).astype(np.int64)
        idx = np.clip(idx, [0, 0, 1], np.array(n1) - 1)
        sd = np.full(n1, 0.5 * vz, np.float32)
        sd[idx[:, 0], idx[:, 1], idx[:, 2]] = -0.5 * vz
    below, sd = sd[:, :, 0], sd[:, :, 1:]
    solid = sd < 0
    # bottom: the solid voxels of the layers within ``band`` of the lowest point, in the x-y columns whose surface
    # (the zero crossing of the distance below the column's lowest solid voxel: exact for planar bottoms) lies
    # within ``band``; as vertical runs [first, last] of layers per column (one run for any convex bottom)
    has = solid.any(2)
    n0 = np.argmax(solid, axis=2)
    s_in = np.take_along_axis(sd, n0[..., None], 2)[..., 0]
    s_out = np.where(n0 > 0, np.take_along_axis(sd, np.maximum(n0 - 1, 0)[..., None], 2)[..., 0], below)
    s_out = np.minimum(s_out, s_in + vz)  # a distance is 1-Lipschitz (FAR beyond a field's grid)
    surface = (n0 + 0.5) * vz - vz * -s_in / np.maximum(s_out - s_in, 1e-9)  # above the lowest point
    bottom = solid & (has & (surface <= band + 1e-9))[..., None]
    bottom[:, :, max(1, int(math.ceil(band / vz))):] = False
    if not bottom.any() and solid.any():
        zmin = int(np.nonzero(solid.any((0, 1)))[0][0])
        bottom[:, :, zmin] = solid[:, :, zmin]
    ci, cj, first, last = _column_runs(bottom)
    runs = {}
    for key in sorted(set(zip(first.tolist(), last.tolist(), strict=True))):
        m = (first == key[0]) & (last == key[1])
        runs[key] = np.stack([ci[m], cj[m]], 1)
    return _Kernel(solid & (sd >= -a), solid & (sd < -a), runs)


def _column_runs(b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertical runs of a boolean (x, y, z) array: x, y, first and last z of each."""
    edge = np.diff(np.pad(b, ((0, 0), (0, 0), (1, 1))).astype(np.int8), axis=2)
    ci, cj, first = np.nonzero(edge == 1)
    last = np.nonzero(edge == -1)[2] - 1  # same (x, y, z) order: the k-th start pairs with the k-th end
    return ci, cj, first, last


def _forward(a: np.ndarray, n: tuple[int, int, int]) -> np.ndarray:
    """Spectrum of a (zero-padded) real lattice: real transform along axis 0, then along axes 1 and 2.

    Transforming a small kernel axis by axis keeps the zero padding out of all but the last pass.
    """
    out = sfft.rfft(a, n=n[0], axis=0, workers=-1)
    out = sfft.fft(out, n=n[1], axis=1, workers=-1, overwrite_x=True)
    return sfft.fft(out, n=n[2], axis=2, workers=-1, overwrite_x=True).astype(np.complex64, copy=False)


def _mirrored(a: _Kernel, b: _Kernel, c: tuple[int, int]) -> bool:
    """Whether b's collision kernels are a's mirrored in x-y: b[i, j] = a[c0 - i, c1 - j]."""
    if a.near.shape[2] != b.near.shape[2]:
        return False
    for pa, pb in ((a.near, b.near), (a.deep, b.deep)):
        i, j = np.arange(pb.shape[0]), np.arange(pb.shape[1])
        si, sj = c[0] - i, c[1] - j
        vi, vj = (si >= 0) & (si < pa.shape[0]), (sj >= 0) & (sj < pa.shape[1])
        m = np.zeros_like(pb)
        m[np.ix_(i[vi], j[vj])] = pa[np.ix_(si[vi], sj[vj])]
        if m.sum() != pa.sum() or not np.array_equal(m, pb):
            return False
    return True


def _negated(a: np.ndarray, axes: tuple[int, ...], conj: bool = False) -> np.ndarray:
    """Copy of a spectrum with its frequency indices negated (k -> -k mod N) along ``axes`` (and conjugated)."""
    out = np.empty_like(a)
    for combo in itertools.product((0, 1), repeat=len(axes)):
        so, sa = [slice(None)] * a.ndim, [slice(None)] * a.ndim
        for ax, part in zip(axes, combo, strict=True):
            so[ax] = slice(0, 1) if part == 0 else slice(1, None)
            sa[ax] = slice(0, 1) if part == 0 else slice(None, 0, -1)
        out[tuple(so)] = a[tuple(sa)]
    return np.conj(out, out=out) if conj else out


def _fold_products(f: list[np.ndarray], g: list[np.ndarray], r1: int, r2: int, w: np.ndarray | None = None
                   ) -> np.ndarray:
    """sum_c f_c * g_c with axes 1 and 2 folded by r1 and r2, so its inverse is the correlation at every r-th
    sample only; ``w`` (r1, 1, r2, 1): block weights (the signal shifted to another residue).

    One plane of axis 0 at a time, so the products and the fold stay in cache (a third of the memory traffic).
    """
    h, n1, n2 = f[0].shape
    out = np.empty((h, n1 // r1, n2 // r2), np.complex64)
    acc, tmp = np.empty((n1, n2), np.complex64), np.empty((n1, n2), np.complex64)
    blocks = acc.reshape(r1, n1 // r1, r2, n2 // r2)
    for k in range(h):
        np.multiply(f[0][k], g[0][k], out=acc)
        for fc, gc in zip(f[1:], g[1:], strict=True):
            acc += np.multiply(fc[k], gc[k], out=tmp)
        if w is not None:
            blocks *= w
        np.sum(blocks, axis=(0, 2), out=out[k])
    return out


def _uint_for(nbits: int) -> type[np.unsignedinteger] | None:
    """The narrowest unsigned integer holding ``nbits`` bits (narrow words: less memory traffic per OR)."""
    for t in (np.uint8, np.uint16, np.uint32, np.uint64):
        if nbits <= 8 * np.dtype(t).itemsize:
            return t
    return None


def _residue_words(b: np.ndarray, rz: int, dtype: type[np.unsignedinteger]) -> np.ndarray:
    """(nx, ny, nz) bool -> (rz, nx, ny) words: word rho has bit q = b[..., rho + rz q] (the layers of a residue)."""
    nx, ny, nz = b.shape
    nbits = 8 * np.dtype(dtype).itemsize
    buf = np.zeros((nx, ny, nbits * rz), bool)
    buf[:, :, :nz] = b
    # one contiguous copy with the bits of a word last, packed flat (words are whole bytes): many times faster
    # than packbits along a short axis
    t = np.ascontiguousarray(buf.reshape(nx, ny, nbits, rz).transpose(3, 0, 1, 2))
    return np.packbits(t.reshape(-1), bitorder="little").view(dtype).reshape(rz, nx, ny)


def _phases(a: np.ndarray, r: tuple[int, int]) -> np.ndarray:
    """a[x, y, ...] -> p[x % rx, y % ry, x // rx, y // ry, ...] (zero padded): the candidates read from one lattice
    origin are then a contiguous block (vectorised ORs instead of strided ones)."""
    rx, ry = r
    if rx == ry == 1:
        return a.reshape(1, 1, *a.shape)
    mx, my = -(-a.shape[0] // rx), -(-a.shape[1] // ry)
    p = np.zeros((mx * rx, my * ry, *a.shape[2:]), a.dtype)
    p[:a.shape[0], :a.shape[1]] = a
    rest = tuple(range(4, a.ndim + 2))
    return np.ascontiguousarray(p.reshape(mx, rx, my, ry, *a.shape[2:]).transpose(1, 3, 0, 2, *rest))


def _or_shifted(p: np.ndarray, axis: int, s: int) -> np.ndarray:
    """q | q shifted back by s along lattice x (axis 0) or y (axis 1), zeros shifted in, for q given split by phase
    (``_phases``), or q | q shifted by s bits (axis 2: the next layers of a residue)."""
    if axis == 2:
        return p | (p >> p.dtype.type(s))
    out = np.empty_like(p)
    r, m = p.shape[axis], p.shape[axis + 2]
    for phi in range(r):  # lattice index r i + phi + s is phase (phi + s) % r, index i + (phi + s) // r
        src_phase, c = (phi + s) % r, (phi + s) // r
        head, tail, src = [slice(None)] * p.ndim, [slice(None)] * p.ndim, [slice(None)] * p.ndim
        head[axis] = tail[axis] = phi
        src[axis] = src_phase
        head[axis + 2], tail[axis + 2], src[axis + 2] = slice(0, max(m - c, 0)), slice(max(m - c, 0), None), \
            slice(min(c, m), None)
        np.bitwise_or(p[tuple(head)], p[tuple(src)], out=out[tuple(head)])
        out[tuple(tail)] = p[tuple(tail)]
    return out


class _Windows:
    """ORs of n consecutive entries of packed arrays, along lattice x (axis 0), y (axis 1) or their bits (axis 2:
    the layers of one residue), cached: by doubling, any n is two ORs of a power-of-two window, so a run of n kernel
    voxels costs one OR at the candidates instead of n. Kept split by candidate phase (``_phases``)."""

    def __init__(self, base: dict, r: tuple[int, int]):
        self.base, self.r = base, r
        self.cache: dict[tuple, np.ndarray] = {}

    def get(self, key: object, axis: int, n: int) -> np.ndarray:
        w = self.cache.get((key, axis, n))
        if w is None:
            if n == 1:
                w = _phases(self.base[key], self.r)
            else:
                p = 1 << (n.bit_length() - 1)
                w = _or_shifted(self.get(key, axis, p // 2), axis, p // 2) if p == n else \
                    _or_shifted(self.get(key, axis, p), axis, n - p)
            self.cache[(key, axis, n)] = w
        return w


@dataclass
class _Taps:
    """ORs to evaluate at the candidates: windows (base key, axis, length) and per orientation (window id, bit
    shift, x and y offset) rows, sorted by shift."""
    specs: list[tuple[object, int, int]] = field(default_factory=list)
    rows: list[np.ndarray] = field(default_factory=list)
    _ids: dict[tuple[object, int, int], int] = field(default_factory=dict)

    def add(self, parts: list[tuple[list[tuple[object, int, int]], np.ndarray, np.ndarray]]) -> None:
        """One orientation's taps: per part, window specs, the spec index of each row and (n, 3) rows of bit
        shift, x and y offset."""
        rows = [np.zeros((0, 4), np.int64)]
        for specs, inv, r in parts:
            ids = np.array([self._id(spec) for spec in specs], np.int64)
            rows.append(np.concatenate([ids[inv][:, None], r], 1))
        m = np.concatenate(rows).astype(np.int64)
        self.rows.append(m[np.lexsort((m[:, 0], m[:, 1]))])

    def _id(self, spec: tuple[object, int, int]) -> int:
        wid = self._ids.setdefault(spec, len(self.specs))
        if wid == len(self.specs):
            self.specs.append(spec)
        return wid

    def count(self) -> int:
        return sum(len(m) for m in self.rows)

    def used(self) -> set[int]:
        return set(np.concatenate(self.rows)[:, 0].tolist()) if self.rows else set()

    def windows(self, win: _Windows) -> list[np.ndarray | None]:
        """The windows of the specs that some tap reads (built now)."""
        used = self.used()
        return [win.get(*spec) if i in used else None for i, spec in enumerate(self.specs)]

    def split_rare(self, window_cost: float, tap_cost: float) -> None:
        """Serve a window of length n (not a power of two) by two taps of its power-of-two window p (at offsets 0
        and n - p: the doubling step done at the candidates) where its taps cost less than building it: sparse
        candidates (the shelf's) make a tap cheap and a lattice-sized window dear."""
        uses = np.bincount(np.concatenate(self.rows)[:, 0], minlength=len(self.specs)) if self.rows else []
        n_specs = len(self.specs)
        target = np.arange(n_specs)  # the window each spec's taps read
        col = np.zeros(n_specs, np.int64)  # the row column of the second half's offset, and the offset
        off = np.zeros(n_specs, np.int64)
        for wid, (key, axis, n) in enumerate(self.specs[:n_specs]):
            p = 1 << (n.bit_length() - 1)
            if p != n and uses[wid] * tap_cost < window_cost:
                pid = self._id((key, axis, p))
                target[wid], col[wid], off[wid] = pid, 1 + (axis + 1) % 3, n - p  # bit shift (z), x or y offset
        split = target != np.arange(n_specs)
        if not split.any():
            return
        for o, m in enumerate(self.rows):
            extra = m[split[m[:, 0]]]
            extra[np.arange(len(extra)), col[extra[:, 0]]] += off[extra[:, 0]]
            m = np.concatenate([m, extra])
            m[:, 0] = target[m[:, 0]]
            self.rows[o] = m[np.lexsort((m[:, 0], m[:, 1]))]

    def evaluate(self, wins: list[np.ndarray], o: int, origin: tuple[int, int], r: tuple[int, int],
                 counts: tuple[int, int], zero: np.ndarray) -> np.ndarray:
        """OR of orientation o's taps at every candidate; the ORs of one bit shift are accumulated, then shifted."""
        rx, ry = r
        X, Y = counts
        m = self.rows[o]
        xa, ya = m[:, 2] + origin[0], m[:, 3] + origin[1]
        total = zero.copy()
        acc, cur = None, 0
        for wid, q0, px, py, i, j in np.stack([m[:, 0], m[:, 1], xa % rx, ya % ry, xa // rx, ya // ry], 1).tolist():
            v = wins[wid][px, py, i:i + X, j:j + Y]
            if acc is None or q0 != cur:
                if acc is not None:
                    total |= acc >> acc.dtype.type(cur) if cur else acc
                acc, cur = v.copy(), q0
            else:
                np.bitwise_or(acc, v, out=acc)
        if acc is not None:
            total |= acc >> acc.dtype.type(cur) if cur else acc
        return total


def _runs_along(b: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs of a boolean (x, y, z) array along ``axis``: x, y, z of each run's first voxel and its length."""
    order = [d for d in range(3) if d != axis] + [axis]
    u, w, f, last = _column_runs(np.transpose(b, order))
    pos = np.empty((3, len(f)), np.int64)
    pos[order[0]], pos[order[1]], pos[axis] = u, w, f
    return pos[0], pos[1], pos[2], last - f + 1


def _run_count(b: np.ndarray, axis: int) -> int:
    """Number of runs of a boolean array along ``axis`` (its False -> True steps)."""
    lead = [slice(None)] * b.ndim
    lead[axis] = slice(0, 1)
    rest, prev = list(lead), list(lead)
    rest[axis], prev[axis] = slice(1, None), slice(0, -1)
    return int(np.count_nonzero(b[tuple(lead)]) + np.count_nonzero(b[tuple(rest)] > b[tuple(prev)]))


def _unique_rows(keys: np.ndarray) -> tuple[list[tuple[int, ...]], np.ndarray]:
    """Distinct rows of an (n, k) non-negative integer array, in order, and each row's index among them."""
    code = np.zeros(len(keys), np.int64)
    for col in keys.T:  # one integer per row (mixed radix)
        code = code * (int(col.max(initial=0)) + 1) + col
    uniq, first, inv = np.unique(code, return_index=True, return_inverse=True)
    return [tuple(keys[i].tolist()) for i in first], inv.reshape(-1)


def _collision_taps(c: int, vox: np.ndarray, rz: int, kb: int, axis: int | None = None
                    ) -> tuple[list[tuple[object, int, int]], np.ndarray, np.ndarray]:
    """A kernel class as few window taps: its runs along x, y or z, whichever axis gives fewest.

    A run along x or y lies on one layer (the residue and bit of that layer); a run along z splits into one window
    of bits per residue (counted as rz taps when choosing). Returns window specs, each run's spec index and
    (n, 3) rows of bit shift, x and y offset."""
    if axis is None:
        axis = min((0, 1, 2), key=lambda d: _run_count(vox, d) * (rz if d == 2 else 1))
    ci, cj, cz, n = _runs_along(vox, axis)
    if axis < 2:
        rho, q0 = (kb + cz) % rz, (kb + cz) // rz
    else:
        z1 = cz + n - 1
        parts = []
        for res in range(rz):
            t0 = cz + (res - kb - cz) % rz  # the run's first layer on this residue
            ok = t0 <= z1
            parts.append(np.stack([np.full(int(ok.sum()), res), (kb + t0[ok]) // rz, ci[ok], cj[ok],
                                   (z1[ok] - t0[ok]) // rz + 1], 1))
        rho, q0, ci, cj, n = np.concatenate(parts).astype(np.int64).reshape(-1, 5).T
    uniq, inv = _unique_rows(np.stack([rho, n], 1))
    return [((c, k[0]), axis, k[1]) for k in uniq], inv, np.stack([q0, ci, cj], 1)


def _support_taps(kern: _Kernel) -> list[tuple[list[tuple[object, int, int]], np.ndarray, np.ndarray]]:
    """The bottom runs of a kernel as window taps: each key's footprint of columns split into runs along x or y,
    whichever gives fewer."""
    out = []
    for key, cols in kern.runs.items():
        fp = np.zeros((*kern.near.shape[:2], 1), bool)
        fp[cols[:, 0], cols[:, 1], 0] = True
        axis = min((0, 1), key=lambda d: _run_count(fp, d))
        ci, cj, _, n = _runs_along(fp, axis)
        uniq, inv = _unique_rows(n[:, None])
        out.append(([(key, axis, k[0]) for k in uniq], inv, np.stack([np.zeros_like(ci), ci, cj], 1)))
    return out


def _unpack(words: np.ndarray, count: int) -> np.ndarray:
    """(X, Y) or (X, Y, w) words -> (X, Y, count) bool: their low ``count`` bits."""
    b = np.ascontiguousarray(words).reshape(*words.shape[:2], -1).view(np.uint8)
    return np.unpackbits(b, axis=2, count=count, bitorder="little").view(bool)


def _height_words(Z: int) -> tuple[type[np.unsignedinteger], int]:
    """Word type and count of a column's Z height bits: one narrow word, or several 64-bit ones."""
    return _uint_for(Z) or np.uint64, max(1, -(-Z // 64))


def _support_masks(touch: np.ndarray, keys: list[tuple[int, int]], kb: int, rz: int, Z: int
                   ) -> dict[tuple[int, int], np.ndarray]:
    """Support of a run of bottom voxels [first, last] (kernel layers) at every lattice column: some layer from
    first - kb to last - 1 touches the background. (nx, ny, words), bit k: the grid's height k.

    The general form (prefix sums over layers); ``_support_words`` is the faster one where a residue's layers fit
    a word."""
    nx, ny, nz = touch.shape
    hit = np.zeros((nx, ny, nz + 1), np.int16 if nz < 2**15 else np.int32)
    np.cumsum(touch, axis=2, out=hit[:, :, 1:])  # hit[..., j + 1] - hit[..., i]: touching layers in [i, j]
    ez = rz * (Z - 1) + 1  # the lattice layer of the kernel's layer 0 at height k is kb + rz k
    dtype, words = _height_words(Z)
    nb = np.dtype(dtype).itemsize * words
    masks: dict[tuple[int, int], np.ndarray] = {}
    for first, last in keys:
        hi, lo = kb + last, first  # layers [lo + rz k, hi + rz k - 1]
        sup = hit[:, :, hi:hi + ez:rz] > hit[:, :, lo:lo + ez:rz]
        p = np.packbits(sup, axis=2, bitorder="little")
        masks[(first, last)] = np.ascontiguousarray(np.pad(p, ((0, 0), (0, 0), (0, nb - p.shape[2])))).view(dtype)
    return masks


def _support_words(touch: np.ndarray, keys: list[tuple[int, int]], kb: int, rz: int
                   ) -> dict[tuple[int, int], np.ndarray]:
    """``_support_masks`` from the touching layers packed per residue ((rz, nx, ny) words): the layers
    [rz k + first, rz k + kb + last - 1] of each residue are a window of bits, so a key is rz ORs of shifted
    windows. (nx, ny) words, bit k: the grid's height k (bits from Z on are not meaningful)."""
    win = _Windows({rho: touch[rho] for rho in range(rz)}, (1, 1))
    masks = {}
    for first, last in keys:
        span = kb + last - first
        acc = None
        for rho in range(rz):
            q_lo, q_hi = -((rho - first) // rz), (first + span - 1 - rho) // rz
            if q_hi < q_lo:
                continue
            w = win.get(rho, 2, q_hi - q_lo + 1)[0, 0] >> touch.dtype.type(q_lo)
            acc = w if acc is None else acc | w
        masks[(first, last)] = acc if acc is not None else np.zeros(touch.shape[1:], touch.dtype)
    return masks


class _DirectCollider:
    """Collision of the two classes' voxels evaluated at the candidates only: per lattice residue of the layers
    below a height step, each column's occupancy is packed as bits (one per height step), so a run of kernel voxels
    along z is a shifted OR of those bits, and a run along x or y one OR of a window of columns (``_Windows``); a
    kernel class is one OR per run, along whichever axis gives it fewest runs (``axis``: that axis for all)."""

    axis: int | None = None

    def __init__(self, occupied: list[np.ndarray], r: tuple[int, int, int], kb: int, counts: tuple[int, int, int],
                 kernels: list[_Kernel]):
        self.occupied, self.r, self.kb, self.counts = occupied, r, kb, counts
        self.dtype = _uint_for(-(-occupied[0].shape[2] // r[2]))  # a residue's layers fit one word
        self.feasible = self.dtype is not None
        self.taps = _Taps()
        if self.feasible:
            for kern in kernels:
                self.taps.add([_collision_taps(c, vox, r[2], kb, self.axis)
                               for c, vox in enumerate((kern.near, kern.deep))])
            size = np.dtype(self.dtype).itemsize
            self.tap_cost = 1.5e-6 + counts[0] * counts[1] * size * 3e-10  # seconds: a call + its memory
            self.window_cost = occupied[0].shape[0] * occupied[0].shape[1] * size * 1.5e-9  # three lattice passes
            self.taps.split_rare(self.window_cost, self.tap_cost)

    def cost(self) -> float:
        if not self.feasible:
            return math.inf
        return self.taps.count() * self.tap_cost + len(self.taps.used()) * self.window_cost

    def run(self, first: list[tuple[int, int, int]], show_progress: bool | None) -> np.ndarray:
        X, Y, Z = self.counts
        rx, ry, rz = self.r
        assert self.dtype is not None
        win = _Windows({(c, rho): w for c, occ in enumerate(self.occupied)
                        for rho, w in enumerate(_residue_words(occ, rz, self.dtype))}, (rx, ry))
        wins = self.taps.windows(win)
        zero = np.zeros((X, Y), self.dtype)
        O = len(self.taps.rows)
        out = np.zeros((X, Y, Z, O), bool)
        for o in progress(range(O), desc="validity (orientations)", total=O, enabled=show_progress):
            out[..., o] = _unpack(self.taps.evaluate(wins, o, first[o][:2], (rx, ry), (X, Y), zero), Z)
        return out


class _SpectralCollider:
    """Collision of the two classes' voxels by FFT correlation over the whole lattice (see ``check_grid``)."""

    def __init__(self, occupied: list[np.ndarray], r: tuple[int, int, int], counts: tuple[int, int, int]):
        self.occupied, self.r, self.counts = occupied, r, counts
        shape = occupied[0].shape
        # layout: the real transform runs along one axis, the other two are folded to the candidates' residues
        # (so the inverse runs on 1 / (r1 r2) of the spectrum); the cheapest such layout
        best = None
        for real in range(3):
            pm = [real] + [d for d in range(3) if d != real]
            nf = (sfft.next_fast_len(shape[real], real=True),
                  *(r[d] * sfft.next_fast_len(-(-(shape[d] + r[d] - 1) // r[d])) for d in pm[1:]))
            size = (nf[0] // 2 + 1) * nf[1] * nf[2]
            cost = size * (1.0 + 2.0 / (r[pm[1]] * r[pm[2]]))
            if best is None or cost < best[0]:
                best = (cost, pm, nf, size)
        _, self.perm, self.nf, self.size = best

    def cost(self, n: int) -> float:
        return n * self.size * 1.2e-8  # seconds: two kernel transforms and products per orientation

    def run(self, kernels: list[_Kernel], first: list[tuple[int, int, int]], rotations: np.ndarray,
            starts: np.ndarray, vxy: tuple[float, float], show_progress: bool | None) -> np.ndarray:
        perm, nf, r = self.perm, self.nf, self.r
        spectra = [_forward(np.ascontiguousarray(occ.astype(np.float32).transpose(perm)), nf)
                   for occ in self.occupied]
        O = len(kernels)
        # an orientation turned 180 degrees about z from another one samples the same object points mirrored in
        # x-y (the lattice is symmetric about the centroid), so its correlation is the other kernel's with the
        # mirrored background: one kernel transform serves both
        turn = np.diag([-1.0, -1.0, 1.0])
        order: list[tuple[int, int | None, tuple[int, int]]] = []
        seen: set[int] = set()
        for o in range(O):
            if o in seen:
                continue
            seen.add(o)
            mate, c = None, (0, 0)
            for q in range(o + 1, O):
                if q not in seen and np.allclose(rotations[q], turn @ rotations[o], atol=1e-9):
                    c = (int(round(-(starts[o, 0] + starts[q, 0]) / vxy[0])),
                         int(round(-(starts[o, 1] + starts[q, 1]) / vxy[1])))
                    if _mirrored(kernels[o], kernels[q], c):
                        mate = q
                        seen.add(q)
                    break
            order.append((o, mate, c))
        mirrored = None
        if any(m is not None for _, m, _ in order):
            # spectrum of B(-x, -y, z): negate the x and y frequencies, or, when one of them is the real axis,
            # conjugate and negate z instead (B is real)
            axes = (1, 2) if perm[0] == 2 else (perm.index(2),)
            mirrored = [_negated(sp, axes, conj=perm[0] != 2) for sp in spectra]
        out = np.zeros((*self.counts, O), bool)
        inv = np.argsort(perm)
        d1, d2 = perm[1], perm[2]
        for o, mate, c in progress(order, desc="validity (orientation pairs)", total=len(order),
                                   enabled=show_progress):
            kern = kernels[o]
            ksize = kern.near.shape
            # flipped kernels turn the correlation into a product of spectra (no conjugate pass); each is placed so
            # the wanted outputs fall on residue 0 of the folded axes
            pad = [0, 0, 0]
            for d in perm[1:]:
                pad[d] = (-(first[o][d] + ksize[d] - 1)) % r[d]
            kk = np.zeros((2, *(ksize[d] + pad[d] for d in perm)), np.float32)
            pp = tuple(slice(pad[d], None) for d in perm)
            kk[(0, *pp)] = kern.near.transpose(perm)[::-1, ::-1, ::-1]
            kk[(1, *pp)] = kern.deep.transpose(perm)[::-1, ::-1, ::-1]
            F = [_forward(kk[0], nf), _forward(kk[1], nf)]
            lag = [pad[d] + ksize[d] - 1 for d in range(3)]  # spectrum index i holds the correlation at i - lag
            for t, spec in [(o, spectra)] + ([(mate, mirrored)] if mate is not None else []):
                weights = [np.ones(1), np.ones(r[d1]), np.ones(r[d2])]
                shifted = False
                post = None
                sel = []
                for j, d in enumerate(perm):
                    if t == o or d == 2:
                        start, step = first[o][d] + lag[d], r[d]
                    else:  # the mate's candidate u reads the mirrored correlation at -u - c
                        start, step = lag[d] - c[d] - first[t][d], -r[d]
                    if j == 0:
                        sel.append((start + step * np.arange(self.counts[d])) % nf[0])
                        continue
                    rho = start % r[d]  # a residue other than 0: fold the shifted signal
                    if rho:
                        shifted = True
                        weights[j] = np.exp(2j * np.pi * np.arange(r[d]) * rho / r[d])
                        ph = np.exp(2j * np.pi * np.arange(nf[j] // r[d]) * rho / nf[j]).astype(np.complex64)
                        ph = ph.reshape([-1 if i == j else 1 for i in range(3)])
                        post = ph if post is None else post * ph
                    sel.append(((start - rho) // r[d] + np.sign(step) * np.arange(self.counts[d])) % (nf[j] // r[d]))
                w = (weights[1][:, None, None, None] * weights[2][None, None, :, None]).astype(np.complex64)
                P = _fold_products(F, spec, r[d1], r[d2], w if shifted else None)
                if post is not None:
                    P *= post
                P = sfft.ifft(P, axis=2, workers=-1, overwrite_x=True)
                P = sfft.ifft(P, axis=1, workers=-1, overwrite_x=True)
                cnt = sfft.irfft(P, n=nf[0], axis=0, workers=-1) / (r[d1] * r[d2])
                out[..., t] = (cnt[np.ix_(*sel)] > 0.5).transpose(inv)
        return out


def check_grid(model: SceneModel, movable: ObjectModel, grid: CandidateGrid, cfg: ImagineConfig,
               show_progress: bool | None = None) -> ValidityResult:
    """Validity of every candidate of ``grid`` (see the module doc), all positions of an orientation at once.

    Lattice: the spacing divides the grid spacing on every axis, so the candidates of an orientation are lattice
    translations of one kernel (the object sampled on the lattice, its lowest layer half a layer above its lowest
    point).

    Colliding: a point of the object deeper than ``collision_tolerance`` in the background. A solid voxel u of the
    kernel lies d(u) inside the object's surface; where the surfaces meet face to face that surface is d(u) beyond
    u, so the penetration is about d(u) - sdf_bg(u + t), whichever lattice layer u is on (a bottom resting on a
    flat support gives the same value from every layer), instead of up to a voxel off. d is quantised to two
    classes (under a mean voxel a: counted as a/2; deeper: 1.25 a), each correlated with the background
    thresholded at -tolerance + that depth: the two spectra products are summed and inverted once, and only at
    the candidates' residues (two axes of the spectrum are folded by their lattice steps per grid step). An
    orientation turned 180 degrees about z from another reuses its kernel spectra against the mirrored background.
    Usually cheaper (all three paper grids), the same classes are evaluated at the candidates only, exactly, as ORs
    of bit-packed lattice columns (``_DirectCollider``: a column's layers of one residue are the bits of a word, one
    per height step; each run of kernel voxels along x, y or z is one OR of a precomputed window); whichever is
    estimated cheaper runs, both give the same answer.

    Supported: some bottom voxel (solid, in the layers within ``support_band`` of the lowest point, in a column
    whose surface is within the band) has background touching (within half a layer of) one of the lattice layers
    up to ``support_gap`` below it; stable: also at the four shifted positions. Per vertical run of bottom voxels
    (first, last layer) the answers at all heights are packed as bits, and the columns of each run are split into
    runs along x or y, so support at one offset is one OR of a window per such run. The gap and the shift are
    quantised to the lattice (``effective``).
    """
    t0 = time.perf_counter()
    X, Y, Z, O = grid.shape
    sp = [grid.xs[1] - grid.xs[0] if X > 1 else None, grid.ys[1] - grid.ys[0] if Y > 1 else None,
          grid.zs[1] - grid.zs[0] if Z > 1 else None]
    vc = cfg.validity
    target = vc.voxel_size
    while True:
        (vx, rx), (vy, ry), (vz, rz) = (_axis_voxel(s, target) for s in sp)
        v = (vx, vy, vz)
        shift = [max(1, int(round(vc.stability_shift / vx))), max(1, int(round(vc.stability_shift / vy)))]
        kb = max(1, int(round(vc.support_gap / vz)))  # lattice layers below a bottom voxel that count as support
        boxes = [_kernel_box(grid.ext_lo[o], grid.ext_hi[o], grid.low[o], v) for o in range(O)]
        starts_a = np.array([b[0] for b in boxes])
        sizes_a = np.array([b[1] for b in boxes])
        off_x = np.rint((starts_a[:, 0] - starts_a[:, 0].min()) / vx).astype(int) + shift[0]
        off_y = np.rint((starts_a[:, 1] - starts_a[:, 1].min()) / vy).astype(int) + shift[1]
        nx = (X - 1) * rx + int((off_x + sizes_a[:, 0]).max()) + shift[0]
        ny = (Y - 1) * ry + int((off_y + sizes_a[:, 1]).max()) + shift[1]
        nz = (Z - 1) * rz + kb + int(sizes_a[:, 2].max())
        if nx * ny * nz <= cfg.validity.max_voxels:
            break
        target *= 1.25  # keep memory bounded on huge workspaces: coarser lattice
    shape = (nx, ny, nz)
    a = float(np.mean(v))
    x0 = grid.xs[0] + starts_a[:, 0].min() - shift[0] * vx
    y0 = grid.ys[0] + starts_a[:, 1].min() - shift[1] * vy
    z0 = grid.zs[0] + 0.5 * vz - kb * vz  # lattice layer kb + rz * k is the kernel's layer 0 at height k
    coords = [x0 + vx * np.arange(nx), y0 + vy * np.arange(ny), z0 + vz * np.arange(nz)]
    sdf = sample_union(background_fields(model, movable.id), coords)
    kernels = _kernels(movable, grid, v, a, cfg.validity.support_band)

    tol = cfg.validity.collision_tolerance
    occupied = [sdf < -tol + depth * a for depth in (_NEAR_DEPTH, _DEEP_DEPTH)]
    keys = sorted({k for kern in kernels for k in kern.runs})
    r = (max(rx, 1), max(ry, 1), max(rz, 1))
    tdtype = _uint_for(-(-nz // r[2]))
    if tdtype is not None:  # touching layers as bits per residue: support is a few shifted windows per key
        masks = _support_words(_residue_words(sdf < 0.5 * vz, r[2], tdtype), keys, kb, r[2])
    else:
        masks = _support_masks(sdf < 0.5 * vz, keys, kb, r[2], Z)
    del sdf
    t_bg = time.perf_counter()

    first = [(int(off_x[o]), int(off_y[o]), kb) for o in range(O)]  # lattice index of each kernel's origin
    direct = _DirectCollider(occupied, r, kb, (X, Y, Z), kernels)
    spectral = _SpectralCollider(occupied, r, (X, Y, Z))
    # the FFT costs the same for any kernel; OR-ing bit-packed columns at the candidates costs per kernel run (along
    # its cheapest axis) and candidate column, plus its windows: cheaper on all the paper grids
    if direct.feasible and direct.cost() < spectral.cost(O):
        colliding = direct.run(first, show_progress)
    else:
        colliding = spectral.run(kernels, first, grid.rotations, starts_a, (vx, vy), show_progress)
    del occupied, direct, spectral

    out_shape = grid.shape
    unsupported = np.zeros(out_shape, bool)
    unstable = np.zeros(out_shape, bool)
    outside = np.zeros(out_shape, bool)
    ws = grid.workspace
    eps = 1e-6
    offsets = [(0, 0), (shift[0], 0), (-shift[0], 0), (0, shift[1]), (0, -shift[1])]
    win = _Windows(masks, r[:2])
    m0 = next(iter(masks.values()), None)
    zero = np.zeros((X, Y, *m0.shape[2:]), m0.dtype) if m0 is not None else np.zeros((X, Y), np.uint8)
    stap = _Taps()
    for o in range(O):
        stap.add(_support_taps(kernels[o]))
    stap.split_rare(nx * ny * zero.itemsize * zero[0, 0].size * 1.5e-9, 1.5e-6 + zero.nbytes * 3e-10)
    swins = stap.windows(win)
    for o in range(O):
        # support and stability: one OR of a window of packed height bits per run of bottom columns and offset
        at = [stap.evaluate(swins, o, (first[o][0] + dx, first[o][1] + dy), r[:2], (X, Y), zero) for dx, dy in offsets]
        unsupported[..., o] = ~_unpack(at[0], Z)
        unstable[..., o] = ~_unpack(np.bitwise_and.reduce(at), Z)
        lo, hi = grid.ext_lo[o], grid.ext_hi[o]
        out_x = (grid.xs + lo[0] < ws.lo[0] - eps) | (grid.xs + hi[0] > ws.hi[0] + eps)
        out_y = (grid.ys + lo[1] < ws.lo[1] - eps) | (grid.ys + hi[1] > ws.hi[1] + eps)
        outside[..., o] = out_x[:, None, None] | out_y[None, :, None]
    valid = ~(colliding | unsupported | unstable | outside)
    t1 = time.perf_counter()
    # the lattice quantises the stability shift and the support gap (to under half a voxel): record what was used
    effective = {"stability_shift": (shift[0] * vx, shift[1] * vy), "support_gap": kb * vz}
    return ValidityResult(valid, colliding, unsupported, unstable, outside, v, shape,
                          {"background": t_bg - t0, "correlation": t1 - t_bg, "total": t1 - t0}, effective)


def check_poses(model: SceneModel, movable: ObjectModel, rotations: np.ndarray, translations: np.ndarray,
                cfg: ImagineConfig, workspace: tuple[np.ndarray, np.ndarray] | None = None,
                chunk_points: int = 4_000_000) -> dict[str, np.ndarray]:
    """Per-point distance-field fallback for arbitrary poses (N rotations about the centroid + translations).

    Vectorised over poses x points in chunks; same definitions as :func:`check_grid`.
    """

    fld = background_union(model, movable.id)
    q = (solid_points(movable) - movable.centroid).astype(np.float32)
    n = len(rotations)
    coll = np.zeros(n, bool)
    sup = np.zeros((5, n), bool)
    steps = np.linspace(0.0, cfg.validity.support_gap, max(2, int(math.ceil(cfg.validity.support_gap / 0.002)) + 1))
    shifts = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], np.float32) * cfg.validity.stability_shift
    per = max(1, chunk_points // max(1, len(q) * len(steps)))
    lo_all = np.zeros((n, 3), np.float32)
    hi_all = np.zeros((n, 3), np.float32)
    for s in range(0, n, per):
        R = rotations[s:s + per].astype(np.float32)
        t = translations[s:s + per].astype(np.float32)
        p = np.einsum("bij,nj->bni", R, q) + t[:, None, :]
        lo_all[s:s + per], hi_all[s:s + per] = p.min(1), p.max(1)
        d = fld.query(p.reshape(-1, 3)).reshape(p.shape[:2])
        coll[s:s + per] = d.min(1) < -cfg.validity.collision_tolerance
        zlow = p[:, :, 2].min(1, keepdims=True)
        # support looks only at each pose's bottom band: query those points alone (a few percent of the solid)
        bi, pi = np.nonzero(p[:, :, 2] <= zlow + cfg.validity.support_band)
        bottom = p[bi, pi]
        for k, sh in enumerate(shifts):
            pts = bottom.copy()
            pts[:, :2] += sh
            hit = np.zeros(len(pts), bool)
            for dz in steps[1:]:
                q2 = pts.copy()
                q2[:, 2] -= dz
                hit |= fld.query(q2) < 0.001
            sup[k, s:s + per] = np.bincount(bi[hit], minlength=len(R)) > 0
    outside = np.zeros(n, bool)
    if workspace is not None:
        wlo, whi = workspace
        outside = np.any(lo_all[:, :2] < wlo[:2] - 1e-6, 1) | np.any(hi_all[:, :2] > whi[:2] + 1e-6, 1)
    unsupported = ~sup[0]
    unstable = ~sup.all(0)
    return {"valid": ~(coll | unsupported | unstable | outside), "colliding": coll, "unsupported": unsupported,
            "unstable": unstable, "outside": outside}


def true_surface_distance(model: SceneModel, movable_id: int) -> Callable[[np.ndarray], np.ndarray]:
    """(N, 3) points -> (N,) distance to the background's surfaces where they are: the other objects' fields as
    they are, the support's with its shells' thickness taken off (the distance to the voxels of the points a
    scan saw). A shelf board's field reaches 1.5 voxels (9 mm at 6 mm) beyond its real front edge, and a bottom
    point lowered past the edge passes within a few millimetres of the board's front face; a goal that balances
    on either tips over when let go."""
    from dream2real.perception.fusion import SHELL_VOXELS
    from dream2real.perception.model import union_fields

    cache = model.__dict__.setdefault("_object_union", {})
    if movable_id not in cache:
        fields = [o.sdf for o in model.objects if o.id != movable_id and o.sdf is not None]
        cache[movable_id] = union_fields(fields) if fields else None
    others, sup = cache[movable_id], model.support.sdf
    plane = np.asarray(model.support_plane, np.float32)

    def query(p: np.ndarray) -> np.ndarray:
        d = others.query(p) if others is not None else np.full(len(p), FAR, np.float32)
        if sup is None:
            return d
        v = sup.query(p)
        # the field is min(height over the plane, shells): where a shell is the nearer, its points lie deeper
        shell = v < p @ plane[:3] + plane[3] - 1e-4
        return np.minimum(d, np.where(shell, v + np.float32(SHELL_VOXELS * sup.voxel_size), v))
    return query


def balanced(model: SceneModel, movable: ObjectModel, rotations: np.ndarray, translations: np.ndarray,
             cfg: ImagineConfig, contact_gap: float = 0.008, margin: float = 0.15) -> np.ndarray:
    """(N,) whether each pose's centre of mass stands over what bears it: inside the outline of its lowest
    points that rest within ``contact_gap`` of the background, by ``margin`` x the square root of that area,
    also when shifted ``stability_shift`` in +-x and +-y (as the support test is).

    The support test (something within ``support_gap`` below a bottom point, also after a small shift) passes
    a bottle standing half over a shelf's edge; one whose centre of mass is not over what it rests on tips over
    when it is let go. The shifts are the placing's error: a bottle whose axis stands 1 cm inside a board's
    front edge balances where it is imagined and tips over when set down a centimetre further out. The centre
    of mass is that of the field's inside (uniform density; the surface points crowd on the top a scan sees
    most), else of the solid's points."""
    surface = true_surface_distance(model, movable.id)
    q = (solid_points(movable) - movable.centroid).astype(np.float32)
    com0 = q.mean(0)
    if movable.sdf is not None and (movable.sdf.values < 0).any():
        inner = np.argwhere(movable.sdf.values < 0)
        com0 = (movable.sdf.origin + movable.sdf.voxel_size * inner.mean(0) - movable.centroid).astype(np.float32)
    # a candidate may hover up to a height step above its support (settle lowers only the chosen one): contact is
    # measured from the lowest gap under its bottom points
    # the support test met something within support_gap of the field, whose shells lie their thickness above the
    # true surface: the lowest true gap is at most that, and the footprint reaches contact_gap beyond it
    from dream2real.perception.fusion import SHELL_VOXELS

    skin = SHELL_VOXELS * model.support.sdf.voxel_size if model.support.sdf is not None else 0.0
    reach = cfg.validity.support_gap + 0.001 + skin + contact_gap
    steps = np.arange(0.0, reach + 1e-9, 0.001, dtype=np.float32)
    sh = cfg.validity.stability_shift
    shifts = np.array([[0.0, 0.0, 0.0], *([[sh, 0, 0], [-sh, 0, 0], [0, sh, 0], [0, -sh, 0]] if sh > 0 else [])],
                      np.float32)
    out = np.zeros(len(rotations), bool)
    for n, (R, t) in enumerate(zip(np.asarray(rotations, np.float32), np.asarray(translations, np.float32),
                                   strict=True)):
        p = q @ R.T + t
        base = p[p[:, 2] <= p[:, 2].min() + cfg.validity.support_band]
        B = (base[None] + shifts[:, None]).reshape(-1, 3)
        gap = np.full(len(B), np.inf, np.float32)
        d0 = surface(B)
        # a shift into a wall (a box's side, a neighbour) brings bottom points that were clear of everything into
        # it at their own height: the wall stops them, it does not bear them
        pushed = (d0 < 0.001) & np.tile(d0[:len(base)] >= 0.001, len(shifts))
        gap[(d0 < 0.001) & ~pushed] = 0.0
        left = np.flatnonzero(d0 >= 0.001)
        for dz in steps[1:]:  # the smallest drop at which each bottom point meets the background (met: no more)
            if not len(left):
                break
            met = surface(B[left] - np.array([0.0, 0.0, dz], np.float32)) < 0.001
            gap[left[met]] = dz
            left = left[~met]
        gap = gap.reshape(len(shifts), len(base))
        com = (com0 @ R.T + t)[:2].astype(np.float64)
        out[n] = all(_over_foot(base[:, :2] + d[:2], g, com + d[:2], contact_gap, margin)
                     for d, g in zip(shifts, gap, strict=True))
    return out


def _over_foot(base: np.ndarray, gap: np.ndarray, com: np.ndarray, contact_gap: float, margin: float) -> bool:
    """Is ``com`` (x-y) inside the outline of the bottom points that rest within ``contact_gap`` of the lowest
    gap, by ``margin`` x the square root of its area? False when nothing is below."""
    from scipy.spatial import ConvexHull, QhullError

    if not np.isfinite(gap.min()):
        return False
    foot = base[gap <= gap.min() + contact_gap].astype(np.float64)
    try:
        hull = ConvexHull(foot)
    except QhullError:  # a point or a line of contact: balanced only with the centre of mass right above it
        return bool(np.linalg.norm(foot - com, axis=1).min() < 0.003)
    inside = float(-(hull.equations[:, :2] @ com + hull.equations[:, 2]).max())  # distance to the nearest edge
    return inside >= margin * np.sqrt(hull.volume)  # a 2-D hull's volume is its area
