"""Candidate grids and the FFT validity checks against per-point and exact mesh checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dream2real.errors import UserError
from dream2real.imagination import GRID_PRESETS, ImagineConfig, parse_grid
from dream2real.imagination.exact import exact_check
from dream2real.imagination.poses import axis_rotations, build_grid
from dream2real.imagination.validity import check_grid, check_poses


def test_axis24_rotations_are_the_proper_signed_permutations():
    R = axis_rotations("axis24")
    assert R.shape == (24, 3, 3)
    assert np.allclose(R[0], np.eye(3))
    assert np.allclose(np.linalg.det(R), 1.0)
    assert len({tuple(r.reshape(-1).astype(int)) for r in R}) == 24
    assert axis_rotations("none").shape == (1, 3, 3)


@pytest.mark.parametrize("name,total", [("shopping", 560_000), ("pool", 112_500), ("shelf", 829_440)])
def test_paper_grid_presets(name, total):
    shape, ori = parse_grid(name)
    n_ori = len(axis_rotations(ori))
    assert int(np.prod(shape)) * n_ori == total
    assert name in GRID_PRESETS


def test_parse_grid_custom_and_bad():
    assert parse_grid("60x40x5") == ((60, 40, 5), None)
    with pytest.raises(UserError):
        parse_grid("lots")


def test_grid_geometry(scene):
    cfg = ImagineConfig(grid=(11, 11, 3), orientations="none").replace(**{"validity.max_height_step": 0.0})
    g = build_grid(scene, scene.object(1), cfg)
    assert g.shape == (11, 11, 3, 1)
    # by default more heights where three would be further apart than max_height_step, same range
    fine = build_grid(scene, scene.object(1), cfg.replace(**{"validity.max_height_step": 0.016}))
    assert fine.shape[2] > 3 and np.diff(fine.zs).max() <= 0.016 + 1e-9
    assert np.isclose(fine.zs[0], g.zs[0]) and np.isclose(fine.zs[-1], g.zs[-1])
    assert np.isclose(g.xs[0], -0.25) and np.isclose(g.xs[-1], 0.25)  # workspace from the model's config
    T = g.poses(np.arange(g.size))
    M = g.motions(np.arange(g.size))
    c = scene.object(1).centroid
    # the motion takes the scanned centroid to the pose's position, and the lowest point to the grid height
    assert np.allclose(np.einsum("nij,j->ni", M[:, :3, :3], c) + M[:, :3, 3], T[:, :3, 3], atol=1e-6)
    i, j, k, o = g.unravel(np.arange(g.size))
    low = (scene.object(1).points - c)[:, 2].min()
    assert np.allclose(T[:, 2, 3] + low, g.zs[k])


def test_too_large_movable(scene):
    with pytest.raises(UserError, match="too large"):
        build_grid(scene, scene.object(4), ImagineConfig(workspace=(-0.05, -0.05, 0.05, 0.05)))


def test_known_cases(scene):
    # heights of the lowest point: 0.012 (just above the box's 1 cm floor), 0.042, 0.072, 0.102
    cfg = ImagineConfig(grid=(51, 51, 4), workspace=(-0.25, -0.25, 0.25, 0.25, 0.012, 0.102))
    mov = scene.object(1)
    g = build_grid(scene, mov, cfg)
    r = check_grid(scene, mov, g, cfg, show_progress=False)

    def cell(x, y, k):
        return np.argmin(abs(g.xs - x)), np.argmin(abs(g.ys - y)), k, 0

    assert r.valid[cell(-0.1, -0.05, 0)]  # free table (1.2 cm gap: supported)
    assert r.colliding[cell(0.1, 0.0, 0)]  # inside the block
    assert r.unsupported[cell(-0.1, -0.05, 2)]  # floating
    assert r.valid[cell(0.05, -0.17, 0)]  # inside the open box, resting on its floor
    assert r.colliding[cell(0.05 + 0.065, -0.17, 0)]  # in the box's wall
    assert r.outside[cell(-0.25, 0.0, 0)]  # sticks out of the workspace
    c = r.counts()
    assert c["sampled"] == g.size and c["valid"] == int(r.valid.sum()) > 0


def test_fft_agrees_with_point_fallback_and_exact_mesh_check(scene):
    cfg = ImagineConfig(grid=(41, 41, 4))
    mov = scene.object(1)
    g = build_grid(scene, mov, cfg)
    r = check_grid(scene, mov, g, cfg, show_progress=False)
    idx = np.random.default_rng(1).choice(g.size, 100, replace=False)
    ws = (g.workspace.lo, g.workspace.hi)
    pp = check_poses(scene, mov, g.rotation_of(idx), g.translations(idx), cfg, ws)
    ex = exact_check(scene, mov, g.rotation_of(idx), g.translations(idx), cfg, ws, samples=1500)
    fft = r.valid.reshape(-1)[idx]
    assert (fft == pp["valid"]).mean() >= 0.95
    assert (fft == ex["valid"]).mean() >= 0.95


def test_axis24_validity_runs_and_matches_points(scene):
    cfg = ImagineConfig(grid=(9, 9, 5), orientations="axis24")
    mov = scene.object(3)  # the can: orientation matters (upright vs lying)
    g = build_grid(scene, mov, cfg)
    r = check_grid(scene, mov, g, cfg, show_progress=False)
    assert r.valid.shape == (9, 9, 5, 24) and r.valid.any()
    idx = np.random.default_rng(2).choice(g.size, 80, replace=False)
    pp = check_poses(scene, mov, g.rotation_of(idx), g.translations(idx), cfg, (g.workspace.lo, g.workspace.hi))
    assert (r.valid.reshape(-1)[idx] == pp["valid"]).mean() >= 0.93


def _lattice_reference(scene, mov, g, cfg, res, idx):
    """The lattice definitions of ``check_grid`` evaluated pose by pose with direct field queries."""
    from dream2real.imagination.validity import _kernel_box, _object_kernel, background_fields

    v = np.array(res.voxel)
    a = float(v.mean())
    fields = background_fields(scene, mov.id)

    def sd(p):
        return np.min([f.query(p.reshape(-1, 3)) for f in fields], axis=0)

    kb = int(round(res.effective["support_gap"] / v[2]))
    sx, sy = np.rint(np.array(res.effective["stability_shift"]) / v[:2]).astype(int)
    out = {k: np.zeros(len(idx), bool) for k in ("colliding", "unsupported", "unstable")}
    for n, (i, j, k, o) in enumerate(zip(*g.unravel(idx), strict=True)):
        kern = _object_kernel(mov, g.rotations[o], g.ext_lo[o], g.ext_hi[o], g.low[o], tuple(v), a,
                              cfg.validity.support_band)
        (x0, y0), _ = _kernel_box(g.ext_lo[o], g.ext_hi[o], g.low[o], tuple(v))
        base = np.array([g.xs[i] + x0, g.ys[j] + y0, g.zs[k] + 0.5 * v[2]])
        tol = cfg.validity.collision_tolerance
        out["colliding"][n] = bool((sd(base + np.argwhere(kern.near) * v) < -tol + 0.5 * a).any()
                                   or (sd(base + np.argwhere(kern.deep) * v) < -tol + 1.25 * a).any())
        bottom = np.array([[ci, cj, lay] for (f0, f1), cols in kern.runs.items() for ci, cj in cols
                           for lay in range(f0, f1 + 1)])
        sup = []
        for dx, dy in [(0, 0), (sx, 0), (-sx, 0), (0, sy), (0, -sy)]:
            p = base + (bottom + [dx, dy, 0]) * v
            probes = p[:, None, :] - np.array([[0.0, 0.0, d * v[2]] for d in range(1, kb + 1)])[None]
            sup.append(bool((sd(probes) < 0.5 * v[2]).any()))
        out["unsupported"][n] = not sup[0]
        out["unstable"][n] = not all(sup)
    return out


@pytest.mark.parametrize("path", ["spectral", "direct"])
@pytest.mark.parametrize("obj_id,grid,orientations", [(3, (21, 19, 4), "yaw8"), (3, (7, 9, 5), "axis24"),
                                                      (1, (25, 25, 3), "none")])
def test_fft_matches_its_lattice_definition(scene, monkeypatch, path, obj_id, grid, orientations):
    # both collision paths (the folded spectra with their layouts and 180-degree mirrored pairs, and the bit-packed
    # columns at the candidates) must give exactly the lattice answer
    from dream2real.imagination import validity

    monkeypatch.setattr(validity._DirectCollider, "cost", lambda self: 0.0 if path == "direct" else np.inf)
    cfg = ImagineConfig(grid=grid, orientations=orientations)
    mov = scene.object(obj_id)
    g = build_grid(scene, mov, cfg)
    r = check_grid(scene, mov, g, cfg, show_progress=False)
    idx = np.random.default_rng(3).choice(g.size, min(150, g.size), replace=False)
    ref = _lattice_reference(scene, mov, g, cfg, r, idx)
    for key, want in ref.items():
        assert (getattr(r, key).reshape(-1)[idx] != want).sum() <= 1, key
    assert r.effective["support_gap"] == pytest.approx(round(cfg.validity.support_gap / r.voxel[2]) * r.voxel[2])


def test_exact_check_supports_a_bottom_resting_inside_a_post_top(scene):
    # the ball's lowest points 1.5 mm into the top of a 3 mm post (within the 2 mm tolerance), the rest of its
    # bottom more than the gap above the table: the rays from the points in the post start inside it and must not
    # measure the post's height as the gap below
    import dataclasses

    import trimesh

    from dream2real.perception.model import ObjectModel, mesh_parts_field

    post = trimesh.creation.cylinder(0.003, 0.05).apply_translation([-0.1, -0.05, 0.025])
    pts = np.asarray(trimesh.sample.sample_surface(post, 500, seed=0)[0], np.float32)
    obj = ObjectModel(9, "post", "post", pts, np.ones_like(pts), np.zeros_like(pts),
                      np.asarray(post.vertices, np.float32), np.asarray(post.faces, np.int32),
                      np.ones((len(post.vertices), 3), np.float32), mesh_parts_field(post, 0.002))
    model = dataclasses.replace(scene, objects=[*scene.objects, obj])
    mov = model.object(1)
    low = float((mov.points - mov.centroid)[:, 2].min())
    T = np.array([[-0.1, -0.05, 0.05 - 0.0015 - low], [-0.1, -0.05, 0.05 + 0.03 - low]])
    ex = exact_check(model, mov, np.repeat(np.eye(3)[None], 2, 0), T, ImagineConfig(), samples=1500)
    assert not ex["colliding"].any()
    assert ex["unsupported"].tolist() == [False, True]


@pytest.mark.parametrize("obj_id,grid,orientations", [(3, (21, 19, 4), "yaw8"), (3, (7, 9, 5), "axis24"),
                                                      (1, (25, 25, 3), "none")])
def test_collision_paths_give_identical_masks(scene, monkeypatch, obj_id, grid, orientations):
    # the spectral path, the bit-packed path with runs along x, y or z (or the cheapest per kernel class), and with
    # windows built or served as two power-of-two taps: one answer, bit for bit
    from dream2real.imagination import validity

    cfg = ImagineConfig(grid=grid, orientations=orientations)
    mov = scene.object(obj_id)
    g = build_grid(scene, mov, cfg)

    def run(path: str, axis: int | None = None, split: bool | None = None) -> np.ndarray:
        with monkeypatch.context() as m:
            m.setattr(validity._DirectCollider, "cost", lambda self: 0.0 if path == "direct" else np.inf)
            m.setattr(validity._DirectCollider, "axis", axis)
            if split is not None:
                orig = validity._Taps.split_rare
                m.setattr(validity._Taps, "split_rare",
                          lambda self, w, t: orig(self, np.inf if split else 0.0, t))
            return check_grid(scene, mov, g, cfg, show_progress=False).colliding

    ref = run("spectral")
    assert ref.any() and not ref.all()
    for axis in (None, 0, 1, 2):
        for split in (None, True, False):
            assert np.array_equal(run("direct", axis, split), ref), (axis, split)


def test_support_words_match_prefix_sums():
    # the bit-window support masks (residue-packed touching layers) and the prefix-sum ones agree bit for bit
    from dream2real.imagination import validity

    rng = np.random.default_rng(4)
    for rz, Z, kb, keys in [(1, 5, 3, [(0, 0), (0, 2)]), (3, 4, 4, [(0, 1), (1, 3), (2, 2)]), (2, 9, 5, [(0, 0)])]:
        nz = (Z - 1) * rz + kb + 6
        touch = rng.random((7, 6, nz)) < 0.15
        ref = validity._support_masks(touch, keys, kb, rz, Z)
        words = validity._support_words(validity._residue_words(touch, rz, validity._uint_for(-(-nz // rz))),
                                        keys, kb, rz)
        for key in keys:
            assert np.array_equal(validity._unpack(words[key], Z), validity._unpack(ref[key], Z)), (rz, key)


def test_residue_words_and_windows():
    from dream2real.imagination import validity

    rng = np.random.default_rng(5)
    b = rng.random((5, 7, 23)) < 0.4
    w = validity._residue_words(b, 3, np.uint8)
    for rho in range(3):
        layers = b[:, :, rho::3]
        want = (layers * (1 << np.arange(layers.shape[2]))).sum(2)
        assert np.array_equal(w[rho], want)
    # windows along x, y (split by phase) and along bits are ORs of consecutive entries
    base = rng.integers(0, 256, (11, 9), dtype=np.uint8)
    win = validity._Windows({0: base}, (3, 2))
    for axis, n in [(0, 1), (0, 3), (0, 5), (1, 4), (1, 7), (2, 3), (2, 6)]:
        p = win.get(0, axis, n)
        for x in range(11):
            for y in range(9):
                if axis == 2:
                    want = np.bitwise_or.reduce([base[x, y] >> s for s in range(n)])
                else:
                    sl = base[x:x + n, y] if axis == 0 else base[x, y:y + n]
                    want = np.bitwise_or.reduce(sl)
                assert p[x % 3, y % 2, x // 3, y // 2] == want, (axis, n, x, y)


def _query_reference(fld, points):
    """Trilinear interpolation indexed with three arrays, as VoxelField.query did before its flat-index form."""
    from dream2real.perception.model import FAR

    pts = np.asarray(points, np.float32)
    g = (pts - fld.origin.astype(np.float32)) / np.float32(fld.voxel_size)
    shape = np.array(fld.values.shape)
    inside = np.all((g >= 0) & (g <= shape - 1), axis=-1)
    out = np.full(pts.shape[:-1], FAR, np.float32)
    gi = g[inside]
    i0 = np.maximum(np.minimum(np.floor(gi).astype(np.int64), shape - 2), 0)
    f = gi - i0
    v = fld.values
    x0, y0, z0 = i0[:, 0], i0[:, 1], i0[:, 2]
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    c00 = v[x0, y0, z0] * (1 - fx) + v[x0 + 1, y0, z0] * fx
    c10 = v[x0, y0 + 1, z0] * (1 - fx) + v[x0 + 1, y0 + 1, z0] * fx
    c01 = v[x0, y0, z0 + 1] * (1 - fx) + v[x0 + 1, y0, z0 + 1] * fx
    c11 = v[x0, y0 + 1, z0 + 1] * (1 - fx) + v[x0 + 1, y0 + 1, z0 + 1] * fx
    out[inside] = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz
    return out


def test_fast_field_query_and_resample_are_identical(scene):
    # the field's flat-index query and the in-place separable resampling change no bit of the values
    from dream2real.imagination import validity

    fld = scene.object(3).sdf
    rng = np.random.default_rng(6)
    pts = fld.origin + (rng.random((5000, 3)) * 1.2 - 0.1) * (fld.upper - fld.origin)
    assert np.array_equal(fld.query(pts), _query_reference(fld, pts))
    axis_coords = fld.origin[0] + np.linspace(-0.01, 0.2, 37)
    got, sl = validity._lin_axis(fld.values, float(fld.origin[0]), fld.voxel_size, axis_coords, 0)
    g = (axis_coords[sl] - fld.origin[0]) / fld.voxel_size
    i0 = np.clip(np.floor(g).astype(np.int64), 0, fld.values.shape[0] - 2)
    f = (g - i0).astype(np.float32)[:, None, None]
    assert np.array_equal(got, fld.values[i0] * (1 - f) + fld.values[i0 + 1] * f)


def test_point_fallback_support_reads_the_bottom_band_alone(scene):
    """check_poses queries only each pose's bottom-band points for support and stability: the same answer as
    querying every point of the solid and keeping the bottom band's hits (its definition)."""
    from dream2real.imagination.poses import solid_points
    from dream2real.imagination.validity import background_union

    cfg = ImagineConfig(grid=(21, 21, 4))
    mov = scene.object(1)
    g = build_grid(scene, mov, cfg)
    idx = np.random.default_rng(5).choice(g.size, 60, replace=False)
    R, t = g.rotation_of(idx), g.translations(idx)
    got = check_poses(scene, mov, R, t, cfg)
    fld = background_union(scene, mov.id)
    q = (solid_points(mov) - mov.centroid).astype(np.float32)
    p = np.einsum("bij,nj->bni", R.astype(np.float32), q) + t.astype(np.float32)[:, None, :]
    bot = p[:, :, 2] <= p[:, :, 2].min(1, keepdims=True) + cfg.validity.support_band
    steps = np.linspace(0.0, cfg.validity.support_gap, max(2, int(np.ceil(cfg.validity.support_gap / 0.002)) + 1))
    shifts = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], np.float32) * cfg.validity.stability_shift
    sup = []
    for sh in shifts:
        hit = np.zeros(bot.shape, bool)
        for dz in steps[1:]:
            q2 = p.copy()
            q2[:, :, :2] += sh
            q2[:, :, 2] -= dz
            hit |= fld.query(q2.reshape(-1, 3)).reshape(bot.shape) < 0.001
        sup.append((hit & bot).any(1))
    sup = np.array(sup)
    assert np.array_equal(got["unsupported"], ~sup[0]) and np.array_equal(got["unstable"], ~sup.all(0))
    assert got["unsupported"].any() and not got["unsupported"].all()  # the sample holds both kinds


def test_a_can_standing_half_off_the_block_is_not_balanced(scene):
    """The support test passes a can whose base is half over the block's edge; the balance test does not:
    its centre of mass is not over what it rests on."""
    from dream2real.imagination.config import ImagineConfig
    from dream2real.imagination.validity import balanced, check_poses

    can = next(o for o in scene.objects if o.name == "can")
    cfg = ImagineConfig()
    # the block's top is at z = 0.05 over x in [0.06, 0.14]; the can (radius 3 cm, 10 cm tall) stands on it
    R = np.repeat(np.eye(3)[None], 3, axis=0)
    t = np.array([[0.10, 0.0, 0.10], [0.075, 0.0, 0.10], [0.058, 0.0, 0.10]]) + (can.centroid - [-0.1, 0.15, 0.05])
    where = dataclasses.replace(cfg, validity=dataclasses.replace(cfg.validity, stability_shift=0.0))
    ok = balanced(scene, can, R, t, where)
    assert ok.tolist() == [True, True, False]  # centred; its base 1.5 cm over the edge; its axis at the edge
    assert check_poses(scene, can, R[2:], t[2:], cfg)["unsupported"].tolist() == [False]  # support alone passes it
    # set down 1 cm further out (the shifts the support test also makes), the second's axis is 5 mm from the edge
    assert balanced(scene, can, R, t, cfg).tolist() == [True, False, False]


def _shelf_board_scene(voxel: float = 0.006):
    """A table with a board 10 cm up whose front edge is at x = 0, seen (as a scan sees furniture) only as points
    of its top and front face: the support's field gives them ``SHELL_VOXELS`` of thickness."""
    import trimesh

    from dream2real.perception.config import PerceptionConfig
    from dream2real.perception.fusion import support_field
    from dream2real.perception.geometry import Support
    from tests.imagination.conftest import build_scene, make_object

    g = np.arange(0.0, 0.2, 0.002)
    ys = np.arange(-0.15, 0.15, 0.002)
    top = np.stack(np.meshgrid(g, ys, [0.1], indexing="ij"), -1).reshape(-1, 3)
    front = np.stack(np.meshgrid([0.0], ys, np.arange(0.08, 0.1, 0.002), indexing="ij"), -1).reshape(-1, 3)
    sup = Support(np.array([0.0, 0.0, 1.0, 0.0]), 0.002, 0.0005, np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                  np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]))
    fld = support_field(sup, np.concatenate([top, front]).astype(np.float32), np.array([-0.3, -0.3, -0.03]),
                        np.array([0.3, 0.3, 0.25]), PerceptionConfig(voxel_size=voxel))
    scene = build_scene(with_box=False)
    scene.support.sdf = fld
    can = make_object(9, "tall can", trimesh.creation.cylinder(0.03, 0.1).apply_translation([-0.2, -0.2, 0.05]),
                      [0.0, 1.0, 0.0])
    scene.objects.append(can)
    return scene, can


def test_a_can_over_a_shelf_boards_edge_is_not_balanced_on_the_fields_skin(monkeypatch):
    """The field of a board seen as points reaches 1.5 voxels (9 mm) beyond its front edge; a can whose axis is at
    the real edge rests on that skin with its centre of mass inside its footprint there, but it tips over when let
    go. The balance test measures the footprint on the board's points, not on the skin."""
    from dream2real.imagination.config import ImagineConfig
    from dream2real.imagination.validity import background_union, balanced, check_poses

    scene, can = _shelf_board_scene()
    cfg = ImagineConfig()
    cfg = dataclasses.replace(cfg, validity=dataclasses.replace(cfg.validity, stability_shift=0.0))  # no shifts
    fld = background_union(scene, can.id)
    edge = [x for x in np.arange(-0.02, 0.01, 0.0005) if fld.query(np.array([[x, 0.0, 0.099]]))[0] < 0][0]
    assert edge < -0.007  # the skin: the field says board 7 mm and more in front of its real edge
    R = np.repeat(np.eye(3)[None], 3, axis=0)
    # the can's bottom 9 mm above the board's top, as a grid pose over the skin hovers before it is settled
    t = np.array([[0.06, 0.0, 0.159], [0.03, 0.0, 0.159], [0.002, 0.0, 0.159]]) + (can.centroid - [-0.2, -0.2, 0.05])
    assert not check_poses(scene, can, R, t, cfg)["unsupported"].any()
    assert balanced(scene, can, R, t, cfg).tolist() == [True, True, False]  # on the board; base 0 to 6 cm; axis at
    # the edge. The same poses against the field as it is (the skin counted as board) call the last one balanced:
    import dream2real.imagination.validity as V

    monkeypatch.setattr(V, "true_surface_distance", lambda model, mid: background_union(model, mid).query)
    assert balanced(scene, can, R, t, cfg).tolist() == [True, True, True]


def test_a_block_near_a_boxs_wall_is_balanced_when_shifted_into_the_wall():
    """Shifted 1 cm toward the wall it stands 5 mm from, a block hovering a centimetre over a box's floor (as grid
    poses do before they are settled) runs into the wall at its own height: the wall stops it, it does not bear
    it, so the block still balances on the floor."""
    import trimesh

    from dream2real.imagination.config import ImagineConfig
    from dream2real.imagination.validity import balanced
    from tests.imagination.conftest import build_scene, make_object

    scene = build_scene()  # its open box: centre (0.05, -0.17), inside y -0.23 .. -0.11, floor top at z = 0.01
    brick = make_object(9, "brick", trimesh.creation.box([0.08, 0.04, 0.03]).apply_translation([-0.2, 0.2, 0.015]),
                        [0.2, 0.2, 0.9])
    scene.objects.append(brick)
    R = np.eye(3)[None]
    for y in (-0.135, -0.17):  # 5 mm from the wall at y = -0.11; in the middle
        t = np.array([[0.05, y, 0.035]]) + (brick.centroid - [-0.2, 0.2, 0.015])
        assert balanced(scene, brick, R, t, ImagineConfig()).tolist() == [True]
