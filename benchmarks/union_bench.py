"""The background's union field: resampled one axis at a time vs queried point by point (run on demand).

    python benchmarks/union_bench.py [--repeats 3]

Builds the union of a furnished scene's fields (a coarse support field plus a dozen object fields on
unaligned lattices, like a shelf scene's scene model) both ways in the same run, checks the values agree,
and prints the speed ratio (this machine is shared: compare the ratio, not the seconds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dream2real.perception.model import FAR, VoxelField, union_fields


def fields(rng: np.random.Generator) -> list[VoxelField]:
    out = [VoxelField(np.array([-0.3, -0.5, -0.03]), 0.00625, rng.normal(0.1, 0.05, (136, 168, 79)).astype(np.float32))]
    for _ in range(12):
        origin = rng.uniform([-0.25, -0.4, -0.01], [0.25, 0.4, 0.02])
        shape = tuple(int(v) for v in rng.integers(16, 60, 3))
        out.append(VoxelField(origin, 0.004, rng.normal(0.05, 0.03, shape).astype(np.float32)))
    return out


def by_query(fs: list[VoxelField]) -> VoxelField:
    """The former way: every point of each field's sub-box queried trilinearly."""
    vs = min(f.voxel_size for f in fs)
    lo = np.min([f.origin for f in fs], axis=0)
    hi = np.max([f.upper for f in fs], axis=0)
    dims = np.ceil((hi - lo) / vs).astype(int) + 1
    values = np.full(tuple(dims), FAR, np.float32)
    axes = [lo[d] + vs * np.arange(dims[d]) for d in range(3)]
    for f in fs:
        sl = [slice(max(int(np.floor((f.origin[d] - lo[d]) / vs)), 0),
                    min(int(np.ceil((f.upper[d] - lo[d]) / vs)) + 1, dims[d])) for d in range(3)]
        sub = np.stack(np.meshgrid(axes[0][sl[0]], axes[1][sl[1]], axes[2][sl[2]], indexing="ij"), -1)
        vals = f.query(sub.reshape(-1, 3)).reshape(sub.shape[:3])
        values[sl[0], sl[1], sl[2]] = np.minimum(values[sl[0], sl[1], sl[2]], vals)
    return VoxelField(lo, float(vs), values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    fs = fields(np.random.default_rng(0))
    t_new, t_old = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        new = union_fields(fs)
        t_new.append(time.perf_counter() - t)
        t = time.perf_counter()
        old = by_query(fs)
        t_old.append(time.perf_counter() - t)
    err = float(np.abs(new.values - old.values).max())
    print(f"union of {len(fs)} fields on {new.values.shape}: separable {min(t_new):.2f} s, point queries "
          f"{min(t_old):.2f} s, ratio {min(t_old) / min(t_new):.1f}x, max difference {err:.2e}")
    assert err < 1e-5, "the two ways disagree"


if __name__ == "__main__":
    main()
