"""The SceneModel: what perception builds from a scan before any instruction arrives.

It holds, per object: identity, per-view masks (as one label image per view),
fused geometry (mesh, coloured surface points with normals) and a signed
distance field; plus the support surfaces (table, shelf, ...: everything in the
scan that is not a segmented object). Later stages read only this interface:
imagination composes "background = support + every object except the movable"
with :meth:`SceneModel.background_field`, and renders coloured points.

On disk (``SCAN/scene_model/``): ``objects.json`` (human-readable summary, also
read by the instruction parser), ``model.json`` (metadata), ``labels.npz``
(per-view label images), and one ``.npz`` + ``.ply`` per object and for the support.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError
from dream2real.scan.camera import Intrinsics

SUPPORT_ID = 0  # id used for the support surfaces in label images and fields
FAR = 1.0  # signed distance reported outside a field's grid (metres): "free space"
MODEL_VERSION = 2  # 2: scan_to_model (a support-aligned frame for scans whose world z is not up)


@dataclass
class VoxelField:
    """A dense signed-distance grid (metres, negative inside) on an axis-aligned box.

    ``values[i, j, k]`` is the distance at ``origin + voxel_size * (i, j, k)``.
    Queries are vectorised trilinear interpolation; points outside the grid get
    ``FAR`` (free space), so a field only needs to cover its object plus a margin.
    """

    origin: np.ndarray  # (3,)
    voxel_size: float
    values: np.ndarray  # (X, Y, Z) float32

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.voxel_size * (np.array(self.values.shape) - 1)

    def query(self, points: np.ndarray) -> np.ndarray:
        """Signed distance at (N, 3) world points, (N,) float32."""
        pts = np.asarray(points, np.float32)
        v = self.values
        g = ((pts - self.origin.astype(np.float32)) / np.float32(self.voxel_size)).reshape(-1, 3).T  # (3, N)
        inside = np.ones(g.shape[1], bool)
        for d in range(3):
            inside &= (g[d] >= 0) & (g[d] <= v.shape[d] - 1)
        out = np.full(g.shape[1], FAR, np.float32)
        if not inside.any():
            return out.reshape(pts.shape[:-1])
        gi = g[:, inside]
        # int32 corners (exact; float32 - int32 is float64, as with int64); clamped to the last cell
        i0 = np.maximum(np.minimum(np.floor(gi).astype(np.int64 if v.size >= 2**31 else np.int32),
                                   (np.array(v.shape) - 2)[:, None]), 0)
        f = gi - i0
        # the eight corners gathered by flat index: several times faster than indexing with three arrays
        sy, sz = v.shape[1] * v.shape[2], v.shape[2]
        dx, dy, dz = (st if n > 1 else 0 for n, st in zip(v.shape, (sy, sz, 1), strict=True))  # a flat axis: itself
        flat = np.ravel(v)
        b = i0[0] * sy + i0[1] * sz + i0[2]
        fx, fy, fz = f[0], f[1], f[2]
        c00 = flat[b] * (1 - fx) + flat[b + dx] * fx
        c10 = flat[b + dy] * (1 - fx) + flat[b + dx + dy] * fx
        c01 = flat[b + dz] * (1 - fx) + flat[b + dx + dz] * fx
        c11 = flat[b + dy + dz] * (1 - fx) + flat[b + dx + dy + dz] * fx
        out[inside] = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz
        return out.reshape(pts.shape[:-1])

    def resample(self, axes: list[np.ndarray]) -> np.ndarray:
        """Values on the regular grid ``axes`` (x, y and z coordinates), FAR outside: trilinear interpolation,
        done one axis at a time (it is separable), far cheaper than :meth:`query` at every grid point."""
        v = self.values
        inside = []
        for d, ax in enumerate(axes):
            g = (np.asarray(ax, np.float64) - float(self.origin[d])) / self.voxel_size
            n = v.shape[d]
            ok = (g >= -1e-6) & (g <= n - 1 + 1e-6)
            i0 = np.clip(np.floor(g).astype(np.int64), 0, max(n - 2, 0))
            f = np.clip(g - i0, 0.0, 1.0).astype(np.float32)
            i1 = np.minimum(i0 + 1, n - 1)
            shape = [1, 1, 1]
            shape[d] = -1
            v = np.take(v, i0, axis=d) * (1 - f).reshape(shape) + np.take(v, i1, axis=d) * f.reshape(shape)
            inside.append(ok)
        mask = inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]
        return np.where(mask, v, np.float32(FAR)).astype(np.float32)

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, triangles: np.ndarray, voxel_size: float = 0.004,
                  margin: float = 0.03) -> VoxelField:
        """Sample a mesh's signed distance on a grid around it (Open3D ray casting, vectorised).

        The sign comes from ray-parity inside tests, so the mesh should be closed;
        TSDF meshes of tabletop objects are closed except where the object touches
        its support, which only affects voxels below the support.
        """
        from dream2real.utils.o3d import import_open3d

        o3d = import_open3d()

        lo = vertices.min(0) - margin
        hi = vertices.max(0) + margin
        dims = np.ceil((hi - lo) / voxel_size).astype(int) + 1
        scene = o3d.t.geometry.RaycastingScene()
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(np.asarray(vertices, np.float32))
        mesh.triangle.indices = o3d.core.Tensor(np.asarray(triangles, np.int32))
        scene.add_triangles(mesh)
        axes = [lo[d] + voxel_size * np.arange(dims[d]) for d in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
        sd = scene.compute_signed_distance(o3d.core.Tensor(grid)).numpy()
        return cls(lo.astype(np.float64), float(voxel_size), sd.reshape(tuple(dims)).astype(np.float32))


def union_fields(fields: list[VoxelField], voxel_size: float | None = None) -> VoxelField:
    """Signed distance of the union of several shapes: the min of their fields on a common grid."""
    if not fields:
        raise ValueError("no fields to combine")
    vs = voxel_size or min(f.voxel_size for f in fields)
    lo = np.min([f.origin for f in fields], axis=0)
    hi = np.max([f.upper for f in fields], axis=0)
    dims = np.ceil((hi - lo) / vs).astype(int) + 1
    values = np.full(tuple(dims), FAR, np.float32)
    axes = [lo[d] + vs * np.arange(dims[d]) for d in range(3)]
    for f in fields:
        # only resample the sub-box each field covers
        sl = []
        for d in range(3):
            a = max(int(np.floor((f.origin[d] - lo[d]) / vs)), 0)
            b = min(int(np.ceil((f.upper[d] - lo[d]) / vs)) + 1, dims[d])
            sl.append(slice(a, b))
        vals = f.resample([axes[0][sl[0]], axes[1][sl[1]], axes[2][sl[2]]])
        values[sl[0], sl[1], sl[2]] = np.minimum(values[sl[0], sl[1], sl[2]], vals)
    return VoxelField(lo, float(vs), values)


def mesh_parts_field(mesh, voxel_size: float = 0.004, margin: float = 0.02) -> VoxelField:
    """Signed distance of a trimesh made of overlapping closed parts: the union (min) of the parts' fields.

    Ray-parity signs are wrong where parts overlap, so each connected part is sampled alone.
    """
    parts = mesh.split(only_watertight=False) if len(mesh.faces) else [mesh]
    fields = [VoxelField.from_mesh(np.asarray(p.vertices), np.asarray(p.faces), voxel_size=voxel_size, margin=margin)
              for p in parts]
    return fields[0] if len(fields) == 1 else union_fields(fields)


@dataclass
class ObjectModel:
    """One object (or the support surfaces, id 0) as perception sees it."""

    id: int
    name: str
    description: str
    points: np.ndarray  # (N, 3) float32 world-frame surface points (fused over all views)
    colors: np.ndarray  # (N, 3) float32 in [0, 1]
    normals: np.ndarray  # (N, 3) float32 unit outward normals
    mesh_vertices: np.ndarray  # (V, 3) float32 TSDF mesh
    mesh_triangles: np.ndarray  # (T, 3) int32
    mesh_colors: np.ndarray  # (V, 3) float32 in [0, 1]
    sdf: VoxelField | None = None
    # points seen in the first view only (the D2R-One-View ablation's visual model)
    first_view_points: np.ndarray | None = None
    first_view_colors: np.ndarray | None = None
    label_confidence: float = 1.0
    label_source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def centroid(self) -> np.ndarray:
        return self.points.mean(0) if len(self.points) else np.zeros(3)

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        return self.points.min(0), self.points.max(0)

    @property
    def size(self) -> np.ndarray:
        lo, hi = self.bbox
        return hi - lo

    def summary(self) -> dict[str, Any]:
        out = {"id": self.id, "name": self.name, "description": self.description,
               "size": np.round(self.size, 4).tolist(), "centroid": np.round(self.centroid, 4).tolist(),
               "num_points": int(len(self.points)), "label_confidence": round(float(self.label_confidence), 3),
               "label_source": self.label_source}
        desc = self.extra.get("describe")
        if desc:  # what perception measured (perception/describe.py): what the lexicon grounds nouns against
            out.update({"shape": desc["shape"], "colours": list(desc["colours"]), "extent": max(desc["size"]),
                        "place": desc.get("place", "")})
            if len(desc["size"]) == 3:  # principal extents, largest first: the lexicon reads proportions
                out["dims"] = [round(float(v), 4) for v in desc["size"]]
        return out

    # ------------------------------------------------------------- persistence
    def _arrays(self) -> dict[str, np.ndarray]:
        arrs = {k: getattr(self, k) for k in ("points", "colors", "normals", "mesh_vertices", "mesh_triangles",
                                              "mesh_colors")}
        if self.first_view_points is not None:
            arrs["first_view_points"] = self.first_view_points
            arrs["first_view_colors"] = self.first_view_colors
        if self.sdf is not None:
            arrs["field_values"] = self.sdf.values
            arrs["field_origin"] = self.sdf.origin
            arrs["field_voxel"] = np.array([self.sdf.voxel_size])
        return arrs

    def save(self, folder: Path, stem: str) -> None:
        # uncompressed: the arrays are float32 fields and points, which zlib shrinks little and slowly (most of
        # a model's save time); np.load reads either kind, so models saved compressed still load
        np.savez(folder / f"{stem}.npz", **self._arrays())
        _write_ply(folder / f"{stem}.ply", self.mesh_vertices, self.mesh_triangles, self.mesh_colors)

    @classmethod
    def load(cls, folder: Path, stem: str, meta: dict[str, Any]) -> ObjectModel:
        with np.load(folder / f"{stem}.npz") as z:
            a = {k: z[k] for k in z.files}
        fld = None
        if "field_values" in a:
            fld = VoxelField(a["field_origin"], float(a["field_voxel"][0]), a["field_values"])
        return cls(int(meta["id"]), meta["name"], meta["description"], a["points"], a["colors"], a["normals"],
                   a["mesh_vertices"], a["mesh_triangles"], a["mesh_colors"], fld, a.get("first_view_points"),
                   a.get("first_view_colors"), float(meta.get("label_confidence", 1.0)),
                   meta.get("label_source", ""), meta.get("extra", {}))


def _write_ply(path: Path, v: np.ndarray, t: np.ndarray, c: np.ndarray) -> None:
    """A coloured mesh viewers can open (MeshLab, Open3D, Blender)."""
    from dream2real.utils.o3d import import_open3d

    o3d = import_open3d()

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v.astype(np.float64)),
                                  o3d.utility.Vector3iVector(t.astype(np.int32)))
    if len(c):
        m.vertex_colors = o3d.utility.Vector3dVector(np.clip(c, 0, 1).astype(np.float64))
    o3d.io.write_triangle_mesh(str(path), m, write_ascii=False)


@dataclass
class SceneModel:
    """Everything later stages need about a scanned scene, independent of any instruction."""

    scan_root: Path
    intrinsics: Intrinsics
    poses: np.ndarray  # (V, 4, 4) camera-to-world
    objects: list[ObjectModel]
    support: ObjectModel  # id SUPPORT_ID: table / shelf / floor surfaces
    labels: np.ndarray  # (V, H, W) uint8 per-view labels: object id, 0 = support/none
    support_plane: np.ndarray  # (4,) a, b, c, d with unit normal pointing up: a x + b y + c z + d = 0
    config: dict[str, Any] = field(default_factory=dict)  # how it was built (back-ends, voxel size, ...)
    timings: dict[str, float] = field(default_factory=dict)
    # (4, 4) rigid transform from the scan's world frame to this model's frame. Identity when the scan's world
    # has z up; for a scan whose world is the camera's frame (one frame, camera at the origin) the model is
    # built in a support-aligned frame (z along the table's normal) and every pose and point in it, and the
    # goal poses imagined from it, are in that frame (``poses`` included)
    scan_to_model: np.ndarray = field(default_factory=lambda: np.eye(4))

    def object(self, obj_id: int) -> ObjectModel:
        for o in self.objects:
            if o.id == obj_id:
                return o
        raise KeyError(obj_id)

    def find(self, name: str) -> ObjectModel:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)

    def background_field(self, exclude: Iterable[int] = ()) -> VoxelField:
        """Signed distance of the support plus every object not in ``exclude``."""
        ex = set(exclude)
        fields = [o.sdf for o in [self.support, *self.objects] if o.id not in ex and o.sdf is not None]
        return union_fields(fields)

    def summaries(self) -> list[dict[str, Any]]:
        from dream2real.perception.supports import furniture_levels, object_base, scene_levels

        levels, furniture = scene_levels(self), furniture_levels(self)
        out = []
        for o in self.objects:
            base = object_base(self, o)
            own = levels.get(o.id, [])
            unit = furniture.get(o.id, [])
            out.append({**o.summary(), "levels": [v.to_dict() for v in own],
                        **({"furniture_levels": [v.to_dict() for v in unit]} if len(unit) > len(own) else {}),
                        "base": round(base, 4) if base is not None else None})
        return out

    # ------------------------------------------------------------- persistence
    def save(self, folder: Path) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for o in self.objects:
            o.save(folder, f"object_{o.id:03d}")
        self.support.save(folder, "support")
        np.savez_compressed(folder / "labels.npz", labels=self.labels)
        self.save_meta(folder)

    def save_meta(self, folder: Path, atomic: bool = False) -> None:
        """``model.json`` and ``objects.json`` only (names and descriptions changed, geometry did not);
        ``atomic``: each file through a temporary file, for a model folder already in use."""
        meta = {
            "version": MODEL_VERSION, "intrinsics": self.intrinsics.to_dict(), "poses": self.poses.tolist(),
            "support_plane": self.support_plane.tolist(), "config": self.config, "timings": self.timings,
            "scan_to_model": np.asarray(self.scan_to_model, float).tolist(),
            "objects": [{**o.summary(), "extra": o.extra} for o in self.objects],
            "support": {**self.support.summary(), "extra": self.support.extra},
        }
        texts = {"model.json": json.dumps(meta, indent=2) + "\n",
                 "objects.json": json.dumps(self.summaries(), indent=2) + "\n"}
        for name, text in texts.items():
            if atomic:
                from dream2real.utils.io import replace_file

                replace_file(Path(folder) / name, text.encode())
            else:
                (Path(folder) / name).write_text(text)

    @classmethod
    def load(cls, folder: Path, scan_root: Path | None = None) -> SceneModel:
        folder = Path(folder)
        try:
            meta = json.loads((folder / "model.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ScanError(f"scene model in {folder} is missing or corrupt ({exc}); rebuild it with "
                            "`dream2real perceive SCAN --rebuild`") from None
        if meta.get("version") != MODEL_VERSION:
            raise ScanError(f"scene model in {folder} has version {meta.get('version')}, expected {MODEL_VERSION}; "
                            "rebuild it with `dream2real perceive SCAN --rebuild`")
        try:
            objects = [ObjectModel.load(folder, f"object_{m['id']:03d}", m) for m in meta["objects"]]
            support = ObjectModel.load(folder, "support", meta["support"])
            with np.load(folder / "labels.npz") as z:
                labels = z["labels"]
        except (OSError, KeyError, ValueError) as exc:
            raise ScanError(f"scene model in {folder} is incomplete ({exc}); rebuild it with "
                            "`dream2real perceive SCAN --rebuild`") from None
        return cls(Path(scan_root) if scan_root else folder.parent, Intrinsics(**meta["intrinsics"]),
                   np.asarray(meta["poses"], float), objects, support, labels, np.asarray(meta["support_plane"]),
                   meta.get("config", {}), meta.get("timings", {}),
                   np.asarray(meta.get("scan_to_model", np.eye(4)), float))


def field_surface(fld: VoxelField) -> np.ndarray:
    """(M, 3) float32 points of a field's zero level set: its sign changes along the lattice edges, placed by
    linear interpolation (where the field's trilinear interpolant crosses zero on each edge)."""
    v = fld.values
    solid = v < 0
    out = []
    for axis in range(3):
        n = v.shape[axis]
        a, b = (np.take(v, np.arange(0, n - 1), axis), np.take(v, np.arange(1, n), axis))
        edge = np.take(solid, np.arange(0, n - 1), axis) != np.take(solid, np.arange(1, n), axis)
        idx = np.argwhere(edge).astype(np.float64)
        va, vb = a[edge], b[edge]
        idx[:, axis] += va / (va - vb)  # the two ends have opposite signs, so va != vb
        out.append(idx)
    pts = np.concatenate(out) if out else np.zeros((0, 3))
    return (fld.origin + fld.voxel_size * pts).astype(np.float32)


def solid_points(obj: ObjectModel) -> np.ndarray:
    """(N, 3) world points that bound the object's solid: its observed surface points plus the zero level set
    of its signed-distance field under them (z up: the model's frame).

    Cameras see a resting object's top and sides only, so its observed points stop millimetres to centimetres
    above the support, while its field (carved down to the support) is solid down to it: a pose's lowest point
    and extents must be the solid's, or imagined goals sink into their support.
    """
    pts = np.asarray(obj.points, np.float32)
    if obj.sdf is None or not len(pts):
        return pts
    surf = field_surface(obj.sdf)
    # only the unseen underside: below the observed points and within their footprint. Sideways the carved
    # solid bulges where few views looked (a box of cookies 1-2 cm wider), which would keep it out of a
    # receptacle it fits in
    lo, hi = pts[:, :2].min(0) - 0.005, pts[:, :2].max(0) + 0.005
    under = (surf[:, 2] < pts[:, 2].min()) & np.all((surf[:, :2] >= lo) & (surf[:, :2] <= hi), axis=1)
    return np.concatenate([pts, surf[under]])


def support_height(model: SceneModel) -> float:
    """Height of the support plane below the scene centre (plane a x + b y + c z + d = 0, c > 0)."""
    a, b, c, d = (float(v) for v in model.support_plane)
    if abs(c) < 1e-6:
        return 0.0
    cx, cy = (model.support.centroid[:2] if len(model.support.points) else (0.0, 0.0))
    return float(-(a * cx + b * cy + d) / c)
