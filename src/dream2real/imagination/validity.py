"""Physical validity of every candidate pose at once.

For a grid of translations, collision and support of one orientation over every position are
correlations of occupancy lattices (the moved object's solid vs the background's), so one FFT
correlation per orientation checks the whole grid (``check_grid``). The lattice spacing is chosen
per axis to divide the grid spacing, so candidate positions fall exactly on lattice points and no
interpolation of counts is needed. ``check_poses`` is the per-point distance-field fallback for
arbitrary poses.

Definitions (shared by both paths and the exact mesh check in :mod:`.exact`):
- colliding: some point of the moved object lies deeper than ``collision_tolerance`` inside the
  background (support + every other object, distractors included: they are physically there);
- supported: some point within ``support_band`` of the object's lowest point has background
  within ``support_gap`` below it;
- stable: still supported when shifted by ``stability_shift`` in +x, -x, +y and -y;
- inside: the moved object's x-y bounding box lies in the workspace.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as sfft

from dream2real.imagination.config import ImagineConfig
from dream2real.imagination.poses import CandidateGrid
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
    return values.take(i0, axis=axis) * (1 - f) + values.take(i0 + 1, axis=axis) * f, sl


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


def _kernel(obj: ObjectModel, R: np.ndarray, lo: np.ndarray, hi: np.ndarray, low: float,
            v: tuple[float, float, float], band: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solid and bottom kernels of the rotated object and the lattice start (object frame)."""
    vx, vy, vz = v
    start = np.array([math.floor(lo[0] / vx + 1e-9) * vx, math.floor(lo[1] / vy + 1e-9) * vy, low + 0.5 * vz])
    n = [int(math.floor((hi[0] - start[0]) / vx + 1e-9)) + 2, int(math.floor((hi[1] - start[1]) / vy + 1e-9)) + 2,
         max(1, int(math.floor((hi[2] - start[2]) / vz + 1e-9)) + 1)]
    coords = [start[d] + v[d] * np.arange(n[d]) for d in range(3)]
    if obj.sdf is not None:
        solid = rotated_solid(obj, R, coords) < 0
    else:
        solid = np.zeros(n, bool)
    if not solid.any():  # no field or thinner than the lattice: voxelise the surface points instead
        q = (obj.points - obj.centroid) @ R.T
        idx = np.rint((q - start) / np.array(v)).astype(np.int64)
        idx = np.clip(idx, 0, np.array(n) - 1)
        solid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    layers = max(1, int(math.ceil(band / vz)))
    bottom = solid.copy()
    bottom[:, :, layers:] = False
    if not bottom.any():
        zmin = int(np.nonzero(solid.any((0, 1)))[0][0])
        bottom[:, :, zmin] = solid[:, :, zmin]
    return solid.astype(np.float32), bottom.astype(np.float32), start


class _Spectral:
    """FFT correlation on a fixed lattice, pruned for small kernels and for the few heights needed.

    The real transform runs along x; a small kernel's zero padding is transformed axis by axis
    only where it is non-zero, and the inverse along z is evaluated only at the grid's heights.
    """

    def __init__(self, shape: tuple[int, int, int], zidx: np.ndarray) -> None:
        self.fast = (sfft.next_fast_len(shape[0], real=True), sfft.next_fast_len(shape[1]),
                     sfft.next_fast_len(shape[2]))
        self.zidx = zidx
        fz = self.fast[2]
        # inverse DFT rows along z for the needed heights (a small matrix product beats a full ifft)
        self.zmat = None
        if len(zidx) <= 16:
            m = np.exp(2j * np.pi * np.outer(np.arange(fz), zidx) / fz) / fz
            self.zmat = m.astype(np.complex64)

    def forward(self, a: np.ndarray) -> np.ndarray:
        fx, fy, fz = self.fast
        out = sfft.rfft(a, n=fx, axis=0, workers=-1)
        out = sfft.fft(out, n=fy, axis=1, workers=-1, overwrite_x=True)
        return sfft.fft(out, n=fz, axis=2, workers=-1, overwrite_x=True).astype(np.complex64, copy=False)

    def correlate(self, F_bg: np.ndarray, kernel: np.ndarray) -> np.ndarray:
        """(fx, fy, Z) correlation sum_u K(u) B(a + u) at the needed heights."""
        P = F_bg * np.conj(self.forward(kernel))
        if self.zmat is not None:
            A = P @ self.zmat
        else:
            A = sfft.ifft(P, axis=2, workers=-1, overwrite_x=True)[:, :, self.zidx]
        A = sfft.ifft(A, axis=1, workers=-1, overwrite_x=True)
        return sfft.irfft(A, n=self.fast[0], axis=0, workers=-1)


def check_grid(model: SceneModel, movable: ObjectModel, grid: CandidateGrid, cfg: ImagineConfig,
               show_progress: bool | None = None) -> ValidityResult:
    """Validity of every candidate of ``grid`` (see the module doc), one FFT correlation per orientation."""
    t0 = time.perf_counter()
    X, Y, Z, O = grid.shape
    sp = [grid.xs[1] - grid.xs[0] if X > 1 else None, grid.ys[1] - grid.ys[0] if Y > 1 else None,
          grid.zs[1] - grid.zs[0] if Z > 1 else None]
    target = cfg.voxel_size
    while True:
        (vx, rx), (vy, ry), (vz, rz) = (_axis_voxel(s, target) for s in sp)
        v = (vx, vy, vz)
        shift = [max(1, int(round(cfg.stability_shift / vx))), max(1, int(round(cfg.stability_shift / vy)))]
        # lattice points below the bottom layer that may hold the support: detects gaps up to ks * vz
        ks = max(1, int(round(cfg.support_gap / vz)))
        # kernel extents per orientation (object frame)
        starts, sizes = [], []
        for o in range(O):
            lo, hi = grid.ext_lo[o], grid.ext_hi[o]
            sx = math.floor(lo[0] / vx + 1e-9) * vx
            sy = math.floor(lo[1] / vy + 1e-9) * vy
            sizes.append([int(math.floor((hi[0] - sx) / vx + 1e-9)) + 2, int(math.floor((hi[1] - sy) / vy + 1e-9)) + 2,
                          max(1, int(math.floor((hi[2] - grid.low[o] - 0.5 * vz) / vz + 1e-9)) + 1)])
            starts.append([sx, sy])
        starts_a, sizes_a = np.array(starts), np.array(sizes)
        off_x = np.rint((starts_a[:, 0] - starts_a[:, 0].min()) / vx).astype(int) + shift[0]
        off_y = np.rint((starts_a[:, 1] - starts_a[:, 1].min()) / vy).astype(int) + shift[1]
        nx = (X - 1) * rx + int((off_x + sizes_a[:, 0]).max()) + shift[0]
        ny = (Y - 1) * ry + int((off_y + sizes_a[:, 1]).max()) + shift[1]
        nz = (Z - 1) * rz + ks + int(sizes_a[:, 2].max())
        if nx * ny * nz <= cfg.max_voxels:
            break
        target *= 1.25  # keep memory bounded on huge workspaces: coarser lattice
    shape = (nx, ny, nz)
    az = ks + rz * np.arange(Z)
    spec = _Spectral(shape, az)
    x0 = grid.xs[0] + starts_a[:, 0].min() - shift[0] * vx
    y0 = grid.ys[0] + starts_a[:, 1].min() - shift[1] * vy
    z0 = grid.zs[0] + 0.5 * vz - ks * vz
    coords = [x0 + vx * np.arange(nx), y0 + vy * np.arange(ny), z0 + vz * np.arange(nz)]
    sdf = sample_union(background_fields(model, movable.id), coords)
    # the object's solid is sampled half a layer inside its lowest point (and on average half a voxel
    # inside its sides), so the background is thickened by that much: a penetration deeper than the
    # tolerance is then caught as the exact check defines it
    B = (sdf < -cfg.collision_tolerance + cfg.collision_thickening * float(np.mean(v))).astype(np.float32)
    touch = sdf < 0.5 * vz  # solid or touching within half a layer
    S = np.zeros(shape, np.float32)
    for k in range(1, ks + 1):
        S[:, :, k:] = np.maximum(S[:, :, k:], touch[:, :, :-k])
    del sdf, touch
    t_bg = time.perf_counter()
    FB = spec.forward(B)
    FS = spec.forward(S)
    del B, S
    out_shape = grid.shape
    colliding = np.zeros(out_shape, bool)
    unsupported = np.zeros(out_shape, bool)
    unstable = np.zeros(out_shape, bool)
    outside = np.zeros(out_shape, bool)
    ws = grid.workspace
    eps = 1e-6
    for o in progress(range(O), desc="validity (orientations)", total=O, enabled=show_progress):
        solid, bottom, _ = _kernel(movable, grid.rotations[o], grid.ext_lo[o], grid.ext_hi[o], grid.low[o], v,
                                   cfg.support_band)
        ax = off_x[o] + rx * np.arange(X)
        ay = off_y[o] + ry * np.arange(Y)
        coll = spec.correlate(FB, solid)
        colliding[..., o] = coll[np.ix_(ax, ay)] > 0.5
        del coll
        sup = spec.correlate(FS, bottom) > 0.5
        unsupported[..., o] = ~sup[np.ix_(ax, ay)]
        st = (sup[np.ix_(ax + shift[0], ay)] & sup[np.ix_(ax - shift[0], ay)]
              & sup[np.ix_(ax, ay + shift[1])] & sup[np.ix_(ax, ay - shift[1])])
        unstable[..., o] = ~st
        del sup
        lo, hi = grid.ext_lo[o], grid.ext_hi[o]
        out_x = (grid.xs + lo[0] < ws.lo[0] - eps) | (grid.xs + hi[0] > ws.hi[0] + eps)
        out_y = (grid.ys + lo[1] < ws.lo[1] - eps) | (grid.ys + hi[1] > ws.hi[1] + eps)
        outside[..., o] = out_x[:, None, None] | out_y[None, :, None]
    valid = ~(colliding | unsupported | unstable | outside)
    t1 = time.perf_counter()
    # the lattice quantises the shift and the support gap (to under half a voxel): record what was used
    effective = {"stability_shift": (shift[0] * vx, shift[1] * vy), "support_gap": ks * vz}
    return ValidityResult(valid, colliding, unsupported, unstable, outside, v, shape,
                          {"background": t_bg - t0, "correlation": t1 - t_bg, "total": t1 - t0}, effective)


def check_poses(model: SceneModel, movable: ObjectModel, rotations: np.ndarray, translations: np.ndarray,
                cfg: ImagineConfig, workspace: tuple[np.ndarray, np.ndarray] | None = None,
                chunk_points: int = 4_000_000) -> dict[str, np.ndarray]:
    """Per-point distance-field fallback for arbitrary poses (N rotations about the centroid + translations).

    Vectorised over poses x points in chunks; same definitions as :func:`check_grid`.
    """
    from dream2real.perception.model import union_fields

    fld = union_fields(background_fields(model, movable.id))
    q = (movable.points - movable.centroid).astype(np.float32)
    n = len(rotations)
    coll = np.zeros(n, bool)
    sup = np.zeros((5, n), bool)
    steps = np.linspace(0.0, cfg.support_gap, max(2, int(math.ceil(cfg.support_gap / 0.002)) + 1))
    shifts = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], np.float32) * cfg.stability_shift
    per = max(1, chunk_points // max(1, len(q) * len(steps)))
    lo_all = np.zeros((n, 3), np.float32)
    hi_all = np.zeros((n, 3), np.float32)
    for s in range(0, n, per):
        R = rotations[s:s + per].astype(np.float32)
        t = translations[s:s + per].astype(np.float32)
        p = np.einsum("bij,nj->bni", R, q) + t[:, None, :]
        lo_all[s:s + per], hi_all[s:s + per] = p.min(1), p.max(1)
        d = fld.query(p.reshape(-1, 3)).reshape(p.shape[:2])
        coll[s:s + per] = d.min(1) < -cfg.collision_tolerance
        zlow = p[:, :, 2].min(1, keepdims=True)
        for k, sh in enumerate(shifts):
            bot = p[:, :, 2] <= zlow + cfg.support_band
            pts = p.copy()
            pts[:, :, :2] += sh
            hit = np.zeros(bot.shape, bool)
            for dz in steps[1:]:
                q2 = pts.copy()
                q2[:, :, 2] -= dz
                hit |= fld.query(q2.reshape(-1, 3)).reshape(bot.shape) < 0.001
            sup[k, s:s + per] = (hit & bot).any(1)
    outside = np.zeros(n, bool)
    if workspace is not None:
        wlo, whi = workspace
        outside = np.any(lo_all[:, :2] < wlo[:2] - 1e-6, 1) | np.any(hi_all[:, :2] > whi[:2] + 1e-6, 1)
    unsupported = ~sup[0]
    unstable = ~sup.all(0)
    return {"valid": ~(coll | unsupported | unstable | outside), "colliding": coll, "unsupported": unsupported,
            "unstable": unstable, "outside": outside}
