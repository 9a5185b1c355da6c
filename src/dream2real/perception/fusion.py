"""Geometry and visual models: per-object TSDF fusion, meshes, coloured points, signed-distance fields.

Fusion uses Open3D's tensor ``VoxelBlockGrid`` (the legacy ScalableTSDFVolume
returns empty meshes on Open3D 0.20). Each object is fused from its eroded
masks only, so its mesh and points hold nothing but that object; the support
("background") is fused from the unlabelled pixels.

Signed distance: the TSDF mesh of an object is open where it rests on its
support and wherever no camera looked, so ray-parity signs are unreliable. The
magnitude is the distance to the fused mesh; the sign comes from space carving
over all used views: a voxel is inside if no view sees through it or sees
another surface there, and some view sees the object in front of it. With one
view that is the object's visible surface extruded down to the support, the
natural one-view model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from dream2real.perception.config import PerceptionConfig
from dream2real.perception.fragments import facing_inside, rim_circle
from dream2real.perception.geometry import Support, View, points_in_hull
from dream2real.perception.model import FAR, SUPPORT_ID, ObjectModel, VoxelField
from dream2real.scan.camera import Intrinsics


@dataclass
class Fused:
    vertices: np.ndarray
    triangles: np.ndarray
    colors: np.ndarray
    normals: np.ndarray


def _o3d():
    from dream2real.utils.o3d import import_open3d

    o3d = import_open3d()
    return o3d, o3d.core


def erode(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` eroded by ``px`` pixels (outside the image counts as outside the mask). Only the mask's
    bounding box (grown by the erosion's reach) is eroded: an object is a small part of the image."""
    if px <= 0:
        return mask
    box = _crop(mask, pad=px + 1)
    out = np.zeros(mask.shape, bool)
    if box is not None:
        out[box] = ndimage.binary_erosion(mask[box], iterations=px)
    return out


def _crop(mask: np.ndarray, pad: int = 1) -> tuple[slice, slice] | None:
    """The mask's bounding box grown by ``pad`` pixels (None for an empty mask)."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return None
    h, w = mask.shape
    return (slice(max(0, rows[0] - pad), min(h, rows[-1] + 1 + pad)),
            slice(max(0, cols[0] - pad), min(w, cols[-1] + 1 + pad)))


_STRIDE = 8  # a multiple of the pixel stride of VoxelBlockGrid.compute_unique_block_coordinates (4 in 0.20)


def tsdf_fuse(views: list[View], masks: list[np.ndarray], intr: Intrinsics, voxel: float,
              depth_max: float = 4.0) -> Fused:
    """Fuse the masked depth of ``views`` into a coloured mesh (vertices, triangles, colours, normals).

    Each view is integrated from the mask's bounding box only, with the principal point moved to match: a
    voxel that projects outside the box would meet masked-out (zero) depth in the full image, so the result
    is the same, while an object's integration costs its own pixels rather than the whole image's.
    """
    o3d, o3c = _o3d()
    # blocks of 8^3 voxels: enough for the largest surface area one view sees, times the truncation band
    area = max((float(np.sum((v.depth[m] / intr.fx) * (v.depth[m] / intr.fy))) for v, m in zip(views, masks,
                                                                                                strict=True)),
               default=0.0)
    blocks = int(min(100000, 400 + 8 * area / (8 * voxel) ** 2))
    vbg = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight", "color"), (o3c.float32, o3c.float32, o3c.float32),
                                        ((1), (1), (3)), voxel, 8, blocks, o3c.Device("CPU:0"))
    used = 0
    for view, m in zip(views, masks, strict=True):
        if m.sum() < 10:
            continue
        rs, cs = _crop(m, pad=4)
        # Open3D finds the blocks to allocate from every STRIDE-th pixel (rows and columns) of the depth image:
        # the box starts on that lattice so the same pixels are sampled as in the whole image
        rs, cs = slice(rs.start - rs.start % _STRIDE, rs.stop), slice(cs.start - cs.start % _STRIDE, cs.stop)
        d = np.where(m[rs, cs], view.depth[rs, cs], 0).astype(np.float32)
        Kc = intr.K.astype(np.float64).copy()
        Kc[0, 2] -= cs.start
        Kc[1, 2] -= rs.start
        K = o3c.Tensor(Kc, o3c.float64)
        di = o3d.t.geometry.Image(o3c.Tensor(d))
        ci = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(view.rgb[rs, cs], np.float32) / 255.0))
        ex = o3c.Tensor(np.linalg.inv(view.pose), o3c.float64)
        try:
            fr = vbg.compute_unique_block_coordinates(di, K, ex, 1.0, depth_max, trunc_voxel_multiplier=4.0)
            vbg.integrate(fr, di, ci, K, K, ex, 1.0, depth_max, trunc_voxel_multiplier=4.0)
        except RuntimeError:  # nothing of the mask within range in this view
            continue
        used += 1
    empty = Fused(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros((0, 3), np.float32),
                  np.zeros((0, 3), np.float32))
    if not used:
        return empty
    try:
        mesh = vbg.extract_triangle_mesh(weight_threshold=0.5)  # one view gives weight 1
    except RuntimeError:
        return empty
    if mesh.vertex.positions.shape[0] == 0:
        return empty
    v = mesh.vertex.positions.numpy().astype(np.float32)
    t = mesh.triangle.indices.numpy().astype(np.int32)
    try:
        c = np.clip(mesh.vertex.colors.numpy(), 0, 1).astype(np.float32)
    except KeyError:
        c = np.full_like(v, 0.5)
    try:
        nrm = mesh.vertex.normals.numpy().astype(np.float32)
    except KeyError:
        nrm = np.zeros_like(v)
    return _clean(Fused(v, t, c, nrm))


def _clean(f: Fused, min_share: float = 0.05) -> Fused:
    """Drop small floating pieces (mixed pixels at silhouettes) and unreferenced vertices."""
    if len(f.triangles) == 0:
        return f
    tri_cl, counts = triangle_clusters(f.triangles, len(f.vertices))
    keep_cl = counts >= max(20, min_share * counts.max())
    keep_t = keep_cl[tri_cl]
    t = f.triangles[keep_t]
    used = np.zeros(len(f.vertices), bool)
    used[t.ravel()] = True
    remap = -np.ones(len(f.vertices), np.int64)
    remap[used] = np.arange(used.sum())
    nrm = f.normals[used]
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(ln > 0, nrm / np.maximum(ln, 1e-12), 0)
    return Fused(f.vertices[used], remap[t].astype(np.int32), f.colors[used], nrm.astype(np.float32))


def triangle_clusters(triangles: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(cluster of each triangle, triangles per cluster): triangles sharing an edge are connected (what
    Open3D's ``cluster_connected_triangles`` computes), as sparse connected components."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    t = np.asarray(triangles, np.int64)
    n = len(t)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    key = e[:, 0] * n_vertices + e[:, 1]
    tri = np.tile(np.arange(n), 3)
    order = np.argsort(key, kind="stable")
    key, tri = key[order], tri[order]
    same = np.flatnonzero(key[1:] == key[:-1])  # consecutive triangles on one edge (a chain where several do)
    g = coo_matrix((np.ones(len(same), np.int8), (tri[same], tri[same + 1])), shape=(n, n))
    _, cl = connected_components(g, directed=False)
    return cl, np.bincount(cl)


def _grid(lo: np.ndarray, hi: np.ndarray, voxel: float, max_voxels: int = 6_000_000) -> tuple[np.ndarray, float, tuple]:
    vs = voxel
    while True:
        dims = np.ceil((hi - lo) / vs).astype(int) + 1
        if np.prod(dims) <= max_voxels:
            return lo, vs, tuple(int(x) for x in dims)
        vs *= 1.25


def _centres(lo: np.ndarray, vs: float, dims: tuple) -> np.ndarray:
    """(X*Y*Z, 3) float32 voxel centres in C order, each axis broadcast into place (no float64 meshgrid)."""
    out = np.empty((*dims, 3), np.float32)
    for d in range(3):
        shape = [1, 1, 1]
        shape[d] = -1
        out[..., d] = (lo[d] + vs * np.arange(dims[d])).astype(np.float32).reshape(shape)
    return out.reshape(-1, 3)


def carve(centres: np.ndarray, views: list[View], labels: list[np.ndarray], oid: int, intr: Intrinsics,
          tol: float) -> np.ndarray:
    """Occupancy of object ``oid`` at voxel centres by space carving (see module docstring)."""
    free = np.zeros(len(centres), bool)
    seen = np.zeros(len(centres), bool)
    h, w = labels[0].shape
    # a voxel found free stays free whatever later views say, so each view only looks at the voxels still open
    alive = np.arange(len(centres))
    c = np.ascontiguousarray(centres, np.float32)
    for view, lab in zip(views, labels, strict=True):
        if not len(alive):
            break
        w2c = np.linalg.inv(view.pose)
        pc = c @ w2c[:3, :3].T.astype(np.float32) + w2c[:3, 3].astype(np.float32)
        z = pc[:, 2]
        front = z > 1e-3
        zs = np.where(front, z, np.float32(1.0))
        u = np.round(intr.fx * pc[:, 0] / zs + intr.cx)
        v = np.round(intr.fy * pc[:, 1] / zs + intr.cy)
        k = np.flatnonzero(front & (u >= 0) & (u < w) & (v >= 0) & (v < h))
        if len(k):
            pix = v[k].astype(np.int64) * w + u[k].astype(np.int64)
            d = view.depth.ravel()[pix]
            own = lab.ravel()[pix] == oid
            has = d > 0
            r = d - z[k]
            # the ray passed through (empty), or someone else's surface is there
            gone = has & ((r > tol) | ((np.abs(r) <= tol) & ~own))
            seen[alive[k]] |= has & own & (r <= tol)  # on or behind this object's surface
            free[alive[k[gone]]] = True
            if gone.any():
                still = np.ones(len(alive), bool)
                still[k[gone]] = False
                alive, c = alive[still], c[still]
    return seen & ~free


def mesh_distance(vertices: np.ndarray, triangles: np.ndarray, q: np.ndarray) -> np.ndarray:
    o3d, o3c = _o3d()
    scene = o3d.t.geometry.RaycastingScene()
    m = o3d.t.geometry.TriangleMesh()
    m.vertex.positions = o3c.Tensor(np.ascontiguousarray(vertices, np.float32))
    m.triangle.indices = o3c.Tensor(np.ascontiguousarray(triangles, np.int32))
    scene.add_triangles(m)
    return scene.compute_distance(o3c.Tensor(np.ascontiguousarray(q, np.float32))).numpy()


# Object fields are truncated: exact within this distance of the surface, this value beyond it (as a TSDF).
# Every consumer compares a field with thresholds of a few voxels (collision depths, contact gaps, the zero
# level), so nothing downstream changes, and a nearest-neighbour query bounded by it is several times faster:
# an unbounded query from a voxel far from every vertex descends most of the tree.
EXACT_BAND_M = 0.03


def surface_distance(f: Fused, pts: np.ndarray, q: np.ndarray, vs: float, bound: float = np.inf) -> np.ndarray:
    """Unsigned distance to the fused surface: nearest vertex far away (cheap), exact near the surface; ``inf``
    where it is ``bound`` or more (the query prunes there)."""
    from scipy.spatial import cKDTree

    if not len(f.triangles):
        return cKDTree(pts).query(q, k=1, workers=-1, distance_upper_bound=bound)[0].astype(np.float32)
    dist = cKDTree(f.vertices).query(q, k=1, workers=-1, distance_upper_bound=bound)[0].astype(np.float32)
    band = dist < 3.0 * vs  # vertex spacing is about a voxel: only here does the difference matter
    if band.any():
        dist[band] = mesh_distance(f.vertices, f.triangles, q[band])
    return dist


def _unsigned(f: Fused, pts: np.ndarray, lost: np.ndarray | None, q: np.ndarray, vs: float,
              bound: float = np.inf) -> np.ndarray:
    """Distance to the object's surface: its mesh and its ``lost`` thin parts' points (``inf`` from ``bound``)."""
    dist = surface_distance(f, pts, q, vs, bound)
    if lost is not None and len(lost):
        from scipy.spatial import cKDTree

        # a thin part's points are its surface, about half a voxel from its axis
        near = cKDTree(lost).query(q, k=1, workers=-1, distance_upper_bound=bound)[0]
        dist = np.minimum(dist, near.astype(np.float32))
    return dist


def _near_geometry(geo: np.ndarray, lo: np.ndarray, vs: float, dims: tuple, band: float) -> np.ndarray:
    """(X*Y*Z,) bool: voxels (centres ``lo + vs * index``) within ``band`` of some point of ``geo`` may be; the
    others are not. Each point's nearest centre, grown by ceil(band / vs) voxels each way (a box, which holds
    the ball): a centre outside it is at least (r + 1/2) voxels from every point along some axis."""
    r = int(np.ceil(band / vs))
    occ = np.zeros(dims, np.uint8)
    if len(geo):
        ijk = np.clip(np.rint((geo - lo) / vs).astype(np.int64), 0, np.asarray(dims) - 1)
        occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = 1
    # a box filter is separable: three 1-D maximum passes instead of one 3-D dilation
    return ndimage.maximum_filter(occ, size=2 * r + 1, mode="constant").reshape(-1).astype(bool)


def rest_height(geo: np.ndarray, support: Support, tol: float = 0.01) -> float:
    """Height above the table of the surface the object's points ``geo`` rest on: the highest support surface
    (a shelf's board) at most ``tol`` under their lowest part whose hull holds their footprint's centre; 0 (the
    table) when none does."""
    if not support.surfaces or not len(geo):
        return 0.0
    h = support.height(geo)
    low = float(np.quantile(h, 0.02))
    centre = support.to_plane2d(geo).astype(np.float64).mean(0, keepdims=True)
    under = [s.height for s in support.surfaces
             if s.height <= low + tol and points_in_hull(centre, s.hull, margin=0.01, many=False)[0]]
    return float(max(under, default=0.0))


def object_field(f: Fused, pts: np.ndarray, views: list[View], labels: list[np.ndarray], oid: int,
                 intr: Intrinsics, support: Support, cfg: PerceptionConfig,
                 lost: np.ndarray | None = None) -> VoxelField:
    """Signed distance of one object: |distance to its mesh| (and to its ``lost`` thin parts' points) with the
    sign of the carved occupancy."""
    vs = cfg.voxel_size
    geo = f.vertices if len(f.triangles) else pts
    if lost is not None and len(lost):
        geo = np.concatenate([geo, lost])
    n = support.plane[:3].astype(np.float32)
    rest = rest_height(geo, support)
    # include the object's footprint on the surface it rests on so the carved volume can reach down to it
    foot = geo - ((support.height(geo) - np.float32(rest))[:, None] * n[None])
    allp = np.concatenate([geo, foot])
    margin = 3 * vs + 0.01
    lo, vs, dims = _grid(allp.min(0) - margin, allp.max(0) + margin, vs, 3_000_000)
    c = _centres(lo, vs, dims)
    tol = max(1.0 * vs, 2.5 * support.sigma, 0.003)
    # nothing below the surface it rests on is the object's: under a shelf's board no view sees, and carving
    # alone would fill the board and the hidden space beneath it down to the table (a tomato on a cabinet's
    # bottom board was 5 cm taller than seen, and every goal imagined for it floated 5 cm over its support)
    above = support.height(c) > rest
    occ = np.zeros(len(c), bool)
    occ[above] = carve(c[above], views, labels, oid, intr, tol)
    if len(views) == 1:  # one view leaves the inside of a bowl or mug behind its near wall uncarved
        occ &= ~open_interior(c, views[0], labels[0] == oid, support, vs)
    # the bounded queries only where some geometry is within the band (the rest reads "beyond" either way)
    near = _near_geometry(geo, lo, vs, dims, EXACT_BAND_M)
    dist = np.full(len(c), np.inf, np.float32)
    dist[near] = _unsigned(f, pts, lost, c[near], vs, EXACT_BAND_M)
    # exact also where the sign changes (the carved side of a surface the views did not see, often far from
    # the mesh): the zero level and every threshold near it then read what the untruncated field gave
    o3 = occ.reshape(dims)
    cube = np.ones((3, 3, 3), bool)
    edge = ((ndimage.binary_dilation(o3, cube) & ~o3) | (ndimage.binary_dilation(~o3, cube) & o3)).reshape(-1)
    far = edge & (dist >= EXACT_BAND_M)
    if far.any():
        dist[far] = _unsigned(f, pts, lost, c[far], vs)
    dist[~far] = np.minimum(dist[~far], np.float32(EXACT_BAND_M))
    sd = np.where(occ, -dist, dist).astype(np.float32)
    return VoxelField(lo.astype(np.float64), float(vs), sd.reshape(dims))


def resting_on(obj: ObjectModel, other: ObjectModel, support: Support, margin: float = 0.01,
               min_points: int = 10, placed: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> float | None:
    """Height above the table of the surface of ``other`` that ``obj`` stands on, or None (a can on a tin).

    ``obj`` stands on ``other`` when what is seen of ``obj`` lies within the footprint of what is seen of
    ``other`` below it, and ``other`` shows upward-facing points under ``obj``'s footprint, below what is seen
    of ``obj``: the height of the highest of them (a lid, a bowl's floor, a plate's face). Furniture is the
    support's (:func:`rest_height`); an object beside another is not within its footprint. ``placed``: each
    object's points' heights and in-plane coordinates by id, filled as they are first needed (a caller asking
    about every pair measures each object once)."""
    from dream2real.perception.geometry import convex_hull_2d
    from dream2real.perception.supports import UP_NORMAL

    if not len(obj.points) or not len(other.points) or len(other.normals) != len(other.points):
        return None
    placed = {} if placed is None else placed
    for o in (obj, other):
        if o.id not in placed:
            placed[o.id] = support.height(o.points), support.to_plane2d(o.points).astype(np.float64)
    (ha, pa), (hb, pb) = placed[obj.id], placed[other.id]
    seen = float(ha.min())
    below = hb <= seen + 0.005
    if below.sum() < min_points or np.any(pb[below].min(0) > pa.max(0) + margin) or \
            np.any(pb[below].max(0) < pa.min(0) - margin):
        return None
    hull, _ = convex_hull_2d(pa)
    up = below & (np.asarray(other.normals, np.float32) @ support.plane[:3].astype(np.float32) > UP_NORMAL)
    up[up] = points_in_hull(pb[up], hull, margin=margin)
    if up.sum() < min_points:
        return None
    around, _ = convex_hull_2d(pb[below])
    if np.mean(points_in_hull(pa, around, margin=margin)) < 0.9:
        return None
    return float(np.percentile(hb[up], 90))  # the highest surface under it (a lower board's points too)


def stand_on_objects(objects: list[ObjectModel], support: Support, carved_through: float = 0.01) -> None:
    """Cut each object's solid at the top of another object it stands on.

    Carving fills an object down to the surface it rests on (:func:`rest_height`: the table or a shelf's
    board); standing on another object (a can on a tin), one view carves it down past the tin's lid, which
    the can hides, into the tin: the can came out 15 cm tall where it is 10, and "on the table". Where the
    solid reaches more than ``carved_through`` below that top, the field is intersected with the space above
    it (the maximum of the two signed distances)."""
    placed: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # each object measured once for all its pairs
    for o in objects:
        if o.sdf is None:
            continue
        tops = [z for other in objects if other.id != o.id
                for z in [resting_on(o, other, support, placed=placed)] if z is not None]
        if not tops:
            continue
        top = max(tops)
        f = o.sdf
        c = _centres(f.origin, f.voxel_size, f.values.shape)
        cut = (np.float32(top) - support.height(c)).reshape(f.values.shape)
        if not np.any((f.values < 0) & (cut > carved_through)):
            continue
        o.sdf = VoxelField(f.origin, f.voxel_size, np.maximum(f.values, cut).astype(np.float32))


def open_interior(centres: np.ndarray, view: View, mask: np.ndarray, support: Support, vs: float) -> np.ndarray:
    """Voxels inside a round container's rim that one view could not see (behind its near wall), as free.

    The prior: a bowl, mug or cup seen from above is open and about rotationally symmetric. Its top edge
    traces a circle on the table plane (:func:`~dream2real.perception.fragments.rim_circle`), part of its
    inner wall is seen facing the rim's axis, and the inner radius at each height is where that wall is.
    Space within that radius, above the lowest inside point seen and below the rim, is empty, though the
    near wall hides it. Objects that are not open containers are left as carved.
    """
    free = np.zeros(len(centres), bool)
    m = mask & view.valid & (np.abs(view.normals).sum(-1) > 0)
    if m.sum() < 100:
        return free
    P, N = view.points[m], view.normals[m]
    h, f2 = support.height(P), support.to_plane2d(P).astype(np.float64)
    rim = rim_circle(h, f2)
    if rim is None:
        return free
    cen, r, top = rim
    rad = np.linalg.norm(f2 - cen, axis=1)
    inward, up = facing_inside(N, f2, cen, support)
    # seen through the opening: the line of sight crosses the rim's plane inside the circle (the outer wall
    # below the rim is seen past it, from outside)
    cam = view.pose[:3, 3].astype(np.float32)
    hc = float(support.height(cam[None])[0])
    if hc <= top:
        return free
    s = np.clip((hc - top) / np.maximum(hc - h, 1e-6), 0.0, 1.0)[:, None]
    cross = support.to_plane2d(cam[None] + s * (P - cam[None])).astype(np.float64)
    through = np.linalg.norm(cross - cen, axis=1) < r - 0.005
    inside = through & (inward | up) & (rad < r - 0.005) & (h < top - 0.01)
    wall = inside & inward & ~up
    if inside.sum() < max(50, 0.05 * len(P)) or wall.sum() < 20:
        return free
    # the inner radius against height, from the wall seen (1 cm bands with enough points; flat beyond them)
    edges = np.arange(float(h[wall].min()), top + 0.01, 0.01)
    bands = [(0.5 * (a + b), float(np.median(rad[wall & (h >= a) & (h < b)])))
             for a, b in zip(edges[:-1], edges[1:], strict=True) if np.sum(wall & (h >= a) & (h < b)) >= 10]
    if not bands:
        return free
    hb, rb = np.array(bands).T
    hv = support.height(centres)
    rc = np.linalg.norm(support.to_plane2d(centres).astype(np.float64) - cen, axis=1)
    margin = max(vs, 0.005)
    floor = float(np.percentile(h[inside], 1))  # the lowest inside point seen (robust to a stray one)
    return (hv > floor + margin) & (hv < top) & (rc < np.interp(hv, hb, rb) - margin)


# Background surfaces seen only as points (shelf boards, sides) get this many voxels of thickness in the support's
# field, so they collide and support; their zero level lies that far outside the points, beyond a board's real
# front edge too (``imagination.validity.true_surface_distance`` takes it off where an edge matters).
SHELL_VOXELS = 1.5


def support_field(support: Support, bg_points: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  cfg: PerceptionConfig) -> VoxelField:
    """Signed distance of the support: the plane's half-space under the table, plus thin shells on the
    other background surfaces (shelf boards and sides, cloths) so they collide and support."""
    lo, vs, dims = _grid(lo, hi, cfg.voxel_size, 2_500_000)
    c = _centres(lo, vs, dims)
    h = support.height(c)
    sd = h.astype(np.float32)
    if len(support.hull) >= 3:
        # beyond the table's extent the half-space is cut off: |h|, at least 0.1 m. From 0.1 m up both are h,
        # so only the voxels below need the (costly) polygon test
        low = np.flatnonzero(h < FAR * 0.1)
        out = ~points_in_hull(support.to_plane2d(c[low]), support.hull, margin=0.01, many=len(c) > 20000)
        sd[low[out]] = np.maximum(np.abs(h[low[out]]), FAR * 0.1)
    elev = bg_points[support.height(bg_points) > support.raised] if len(bg_points) else bg_points
    if len(elev):
        idx = np.floor((elev - lo) / vs + 0.5).astype(np.int64)
        ok = np.all((idx >= 0) & (idx < np.array(dims)), axis=1)
        # truncated like the objects' fields: the distance transform only over the points' box grown by the
        # exact band (beyond it every voxel is at least that far from them), not the whole, mostly empty grid
        idx = idx[ok]
        k = int(np.ceil(EXACT_BAND_M / vs))
        a, b = np.maximum(idx.min(0) - k, 0), np.minimum(idx.max(0) + k + 1, np.array(dims))
        occ = np.zeros(tuple(b - a), bool)
        occ[tuple((idx - a).T)] = True
        dist = np.full(dims, EXACT_BAND_M, np.float32)
        box = tuple(slice(int(i), int(j)) for i, j in zip(a, b, strict=True))
        dist[box] = np.minimum(ndimage.distance_transform_edt(~occ).astype(np.float32) * vs, EXACT_BAND_M)
        shell = dist.reshape(-1) - SHELL_VOXELS * vs
        sd = np.minimum(sd, shell)
    return VoxelField(lo.astype(np.float64), float(vs), sd.reshape(dims))


def view_votes(points: np.ndarray, views: list[View], labels: list[np.ndarray], oid: int, intr: Intrinsics,
               tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(support, conflict) view counts per surface point of object ``oid``: views that see the point on a
    pixel labelled ``oid`` at its depth, and views that see through it or see another surface there."""
    sup = np.zeros(len(points), np.int64)
    con = np.zeros(len(points), np.int64)
    h, w = labels[0].shape
    c = np.ascontiguousarray(points, np.float32)
    for view, lab in zip(views, labels, strict=True):
        w2c = np.linalg.inv(view.pose)
        pc = c @ w2c[:3, :3].T.astype(np.float32) + w2c[:3, 3].astype(np.float32)
        z = pc[:, 2]
        front = z > 1e-3
        zs = np.where(front, z, np.float32(1.0))
        u = np.round(intr.fx * pc[:, 0] / zs + intr.cx)
        v = np.round(intr.fy * pc[:, 1] / zs + intr.cy)
        k = np.flatnonzero(front & (u >= 0) & (u < w) & (v >= 0) & (v < h))
        if not len(k):
            continue
        pix = v[k].astype(np.int64) * w + u[k].astype(np.int64)
        d = view.depth.ravel()[pix]
        own = lab.ravel()[pix] == oid
        r = d - z[k]
        has = d > 0
        sup[k] += has & own & (np.abs(r) <= tol)
        con[k] += has & ((r > tol) | ((np.abs(r) <= tol) & ~own))
    return sup, con


def lost_parts(f: Fused, views: list[View], labels: list[np.ndarray], oid: int, intr: Intrinsics, vs: float,
               min_views: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Surface the object's masks show but its TSDF mesh lost: parts under about two voxels across.

    A screwdriver's 6 mm shaft, seen from opposite sides, averages away in a 4 mm TSDF (and its eroded
    masks are empty), so the mesh ends at the handle and the object's box and footprint are half its
    length. Here every view's (uneroded) masked depth is voxelised; of the voxels over two voxels from every
    mesh vertex, one point each (the mean of its samples, with the mean colour) is kept where at least
    ``min_views`` views see it as this object and at most half as many see through it or see something else
    there: a region that a few views' masks give the object by mistake (a shelf's panel beside it) is
    contradicted by the others, as the TSDF's averaging would have it.
    """
    from scipy.spatial import cKDTree

    P, C, V = [], [], []
    for k, (view, lab) in enumerate(zip(views, labels, strict=True)):
        m = (lab == oid) & view.valid
        if m.any():
            P.append(view.points[m])
            C.append(view.rgb[m])
            V.append(np.full(int(m.sum()), k, np.int64))
    empty = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    if not P:
        return empty
    pts, cols, vid = np.concatenate(P), np.concatenate(C), np.concatenate(V)
    if len(f.vertices):
        d = cKDTree(f.vertices).query(pts, k=1, distance_upper_bound=2.0 * vs, workers=-1)[0]
        far = np.isinf(d)
        pts, cols, vid = pts[far], cols[far], vid[far]
    if len(pts) < min_views:
        return empty
    key = np.floor(pts / vs).astype(np.int64)
    key -= key.min(0)
    span = key.max(0) + 1
    flat = (key[:, 0] * span[1] + key[:, 1]) * span[2] + key[:, 2]
    cells, inv = np.unique(flat, return_inverse=True)
    # distinct views per voxel
    pairs = np.unique(inv * len(views) + vid)
    n_views = np.bincount(pairs // len(views), minlength=len(cells))
    n = np.bincount(inv, minlength=len(cells)).astype(np.float64)
    mean_p = np.stack([np.bincount(inv, pts[:, i], len(cells)) for i in range(3)], 1) / n[:, None]
    mean_c = np.stack([np.bincount(inv, cols[:, i].astype(np.float64), len(cells)) for i in range(3)], 1) / n[:, None]
    ok = n_views >= min_views
    mean_p, mean_c = mean_p[ok], mean_c[ok]
    if len(mean_p):
        sup, con = view_votes(mean_p, views, labels, oid, intr, max(vs, 0.003))
        ok = (sup >= min_views) & (2 * con <= sup)
        mean_p, mean_c = mean_p[ok], mean_c[ok]
    if len(mean_p) and len(f.vertices):
        keep = _attached(mean_p, f.vertices, vs)
        mean_p, mean_c = mean_p[keep], mean_c[keep]
    return mean_p.astype(np.float32), (mean_c / 255.0).astype(np.float32)


def _attached(p: np.ndarray, mesh: np.ndarray, vs: float) -> np.ndarray:
    """(N,) the points ``p`` in chains (neighbours within two voxels) that reach within three voxels of the mesh:
    a lost part is a part of the object (a shaft from its handle), not surface somewhere else that some views'
    masks gave it (a shelf's bottom board, far below the piece of the shelf the object is)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(p)
    pairs = cKDTree(p).query_pairs(2.0 * vs, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    touch = np.isfinite(cKDTree(mesh).query(p, k=1, distance_upper_bound=3.0 * vs)[0])
    return np.isin(comp, np.unique(comp[touch]))


def first_view_cloud(view: View, mask: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    from dream2real.perception.associate import voxel_down

    m = mask & view.valid
    p = view.points[m].astype(np.float32)
    c = view.rgb[m].astype(np.float32) / 255.0
    p, c = voxel_down(p, voxel / 2, c)
    return p.astype(np.float32), c.astype(np.float32)


def build_object(oid: int, views: list[View], labels: list[np.ndarray], intr: Intrinsics, support: Support,
                 pts: np.ndarray, cfg: PerceptionConfig) -> ObjectModel:
    scale = views[0].shape[1] / 640
    px = int(round(cfg.erode_px * scale)) if cfg.erode_px > 0 else 0
    px = max(1, px) if cfg.erode_px > 0 else 0
    masks = [erode(lab == oid, px) for lab in labels]
    if sum(int(m.sum()) for m in masks) < 30:  # too thin to erode: fuse unshrunk
        masks = [lab == oid for lab in labels]
    f = tsdf_fuse(views, masks, intr, cfg.voxel_size)
    if len(f.vertices) == 0:  # nothing fused (tiny or only seen at grazing angles): fall back to points
        p = pts.astype(np.float32)
        f = Fused(p, np.zeros((0, 3), np.int32), np.full_like(p, 0.5), np.zeros_like(p))
    fv_p, fv_c = first_view_cloud(views[0], erode(labels[0] == oid, px), cfg.voxel_size)
    if len(fv_p) == 0:
        fv_p, fv_c = first_view_cloud(views[0], labels[0] == oid, cfg.voxel_size)
    lost_p, lost_c = lost_parts(f, views, labels, oid, intr, cfg.voxel_size) if len(f.triangles) else (
        np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    sdf = object_field(f, pts, views, labels, oid, intr, support, cfg, lost_p)
    # the lost parts join the points (boxes, footprints, collisions), not the mesh, which has no faces for them
    points = np.concatenate([f.vertices, lost_p]) if len(lost_p) else f.vertices
    colors = np.concatenate([f.colors, lost_c]) if len(lost_p) else f.colors
    normals = np.concatenate([f.normals, np.zeros_like(lost_p)]) if len(lost_p) else f.normals
    return ObjectModel(oid, f"object {oid}", "", points, colors, normals, f.vertices, f.triangles, f.colors,
                       sdf, fv_p, fv_c)


def build_support(views: list[View], labels: list[np.ndarray], intr: Intrinsics, support: Support,
                  objects: list[ObjectModel], structure: np.ndarray, cfg: PerceptionConfig) -> ObjectModel:
    """The background model: support surfaces and scene structure near the objects (not the whole room)."""
    from dream2real.perception.associate import voxel_down

    scale = views[0].shape[1] / 640
    px = max(1, int(round(cfg.erode_px * scale))) if cfg.erode_px > 0 else 0
    # region of interest in the support's frame: the table's extent, heights from just under it to above
    # the tallest object or structure
    if len(support.hull) >= 3:
        lo2, hi2 = support.hull.min(0) - 0.02, support.hull.max(0) + 0.02
    else:
        allp = np.concatenate([o.points for o in objects]) if objects else views[0].points[views[0].valid]
        p2 = support.to_plane2d(allp)
        lo2, hi2 = p2.min(0) - 0.2, p2.max(0) + 0.2
    tops = [float(support.height(o.points).max()) for o in objects if len(o.points)]
    if len(structure):
        tops.append(float(np.percentile(support.height(structure), 99)))
    top = max(tops, default=0.1) + 0.05
    masks, bg_pts, bg_cols = [], [], []
    for view, lab in zip(views, labels, strict=True):
        bgm = erode(view.valid & (lab == 0), px)
        p = view.points
        hh = support.height(p)
        p2 = support.to_plane2d(p)
        roi = (hh > -0.03) & (hh < top) & np.all((p2 >= lo2) & (p2 <= hi2), axis=-1)
        m = bgm & roi
        masks.append(m)
        sub = m.copy()
        sub[::2, :] = False  # half the pixels are plenty for the support's point model
        bg_pts.append(p[sub])
        bg_cols.append(view.rgb[sub].astype(np.float32) / 255.0)
    # the support is large: fuse it at twice the object voxel size unless the user asked for fine voxels
    f = tsdf_fuse(views, masks, intr, max(cfg.voxel_size, 0.004))
    P = np.concatenate(bg_pts).astype(np.float32) if bg_pts else np.zeros((0, 3), np.float32)
    C = np.concatenate(bg_cols).astype(np.float32) if bg_cols else np.zeros((0, 3), np.float32)
    P, C = voxel_down(P, cfg.voxel_size, C)
    geo = np.concatenate([P, structure.astype(np.float32)]) if len(structure) else P
    n = support.plane[:3].astype(np.float32)
    corners = []
    for a in (lo2[0], hi2[0]):
        for b in (lo2[1], hi2[1]):
            base = support.basis[0] * a + support.basis[1] * b - support.plane[3] * support.plane[:3]
            corners += [base - 0.03 * n, base + top * n]
    corners = np.asarray(corners, np.float32)
    fld = support_field(support, geo, corners.min(0), corners.max(0), cfg)
    fv = labels[0] == 0
    fv_p, fv_c = first_view_cloud(views[0], erode(fv & views[0].valid, px), cfg.voxel_size * 2)
    nrm = f.normals if len(f.vertices) else np.zeros_like(P)
    pts = f.vertices if len(f.vertices) else P
    cols = f.colors if len(f.vertices) else C
    return ObjectModel(SUPPORT_ID, "support", "the support surfaces (table, shelves) and scene structure", pts,
                       cols, nrm, f.vertices, f.triangles, f.colors, fld, fv_p, fv_c, 1.0, "geometry")
