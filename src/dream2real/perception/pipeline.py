"""Scan -> SceneModel: support, segmentation, association, fusion, labels; cached in ``SCAN/scene_model/``."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError
from dream2real.perception.config import PerceptionConfig, warn
from dream2real.perception.model import SceneModel
from dream2real.scan.format import Scan, depth_name, load_scan, rgb_name
from dream2real.utils.progress import progress

CACHE_DIR = "scene_model"


def select_views(n: int, cfg: PerceptionConfig) -> list[int]:
    """The first view always; then at most ``cfg.views - 1`` more spread evenly over the scan."""
    if cfg.one_view or n == 1:
        return [0]
    if cfg.views <= 0 or cfg.views >= n:
        return list(range(n))
    rest = np.linspace(1, n - 1, max(cfg.views - 1, 1)).round().astype(int)
    return [0, *sorted(set(rest.tolist()))]


def scan_fingerprint(scan: Scan) -> str:
    """Changes when the scan's poses, camera or images change (sizes and mtimes, not contents: fast)."""
    h = hashlib.sha256()
    for name in ("poses.txt", "camera.json"):
        p = scan.root / name
        h.update(p.read_bytes() if p.is_file() else b"")
    for i in range(scan.num_views):
        for rel in (rgb_name(i), depth_name(i)):
            st = (scan.root / rel).stat()
            h.update(f"{rel}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:20]


def build_scene_model(scan: Scan, cfg: PerceptionConfig | None = None) -> SceneModel:
    """Build the instruction-independent SceneModel of ``scan`` (see docs/PERCEPTION.md)."""
    from dream2real.perception.associate import associate, pose_consistent
    from dream2real.perception.fusion import build_object, build_support
    from dream2real.perception.geometry import find_support, make_view, support_frame, transform_view
    from dream2real.perception.labels import LabelContext, make_labeler
    from dream2real.perception.segment import SEGMENTERS

    cfg = cfg or PerceptionConfig()
    if cfg.voxel_size <= 0 or cfg.voxel_size > 0.05:
        raise ScanError(f"voxel size {cfg.voxel_size} m is out of range; use e.g. 0.004 (4 mm) or 0.002")
    notes: list[str] = []
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    intr = scan.intrinsics
    # fail on unusable back-end names before the slow work
    segmenter = SEGMENTERS.create(cfg.segmenter, cfg, scan)
    labeler, label_name = make_labeler(cfg, scan)

    idx = select_views(scan.num_views, cfg)
    views = []
    for i in progress(idx, desc="reading views", total=len(idx)):
        raw = scan.depth(i)
        holes = float(np.mean(~(raw > 0)))
        v = make_view(i, scan.rgb(i), raw, scan.poses[i], intr)
        if holes > 0.5:
            warn(f"view {i}: {holes:.0%} of the depth image has no reading; its geometry will be sparse", notes)
        views.append(v)
    timings["read"] = time.perf_counter() - t0

    t = time.perf_counter()
    rng = np.random.default_rng(0)
    support = find_support(views[0], cfg.min_height, rng)
    to_model = support_frame(views[0], support)
    if to_model is not None:  # the scan's world z is not up (a camera-frame capture): work support-aligned
        views = [transform_view(v, to_model) for v in views]
        rng = np.random.default_rng(0)
        support = find_support(views[0], cfg.min_height, rng)
    else:
        to_model = np.eye(4)
    # views whose depth contradicts the first view under the given poses would corrupt fusion: leave them out
    kept = [views[0]]
    for v in views[1:]:
        tol = max(0.02, 4 * support.thr)
        # both ways: a pose that is off puts one view's surfaces in front of what the other saw
        ss = [x for x in (pose_consistent(views[0], v, intr, rng, tol), pose_consistent(v, views[0], intr, rng, tol))
              if x is not None]
        s = min(ss) if ss else None
        if s is not None and s < 0.5:
            warn(f"view {v.index}: its depth disagrees with the first view under the given poses "
                 f"({s:.0%} agreement); the view is ignored (check poses.txt)", notes)
            continue
        kept.append(v)
    views = kept
    timings["support"] = time.perf_counter() - t

    t = time.perf_counter()
    seg0 = segmenter.segment(views[0], support, intr)
    timings["segment"] = time.perf_counter() - t
    t = time.perf_counter()
    assoc = associate(views, support, seg0, intr, cfg, notes)
    timings["associate"] = time.perf_counter() - t
    if not assoc.points:
        warn("no objects found on the support surface (is the table empty, or are the objects flatter than "
             f"{2.5 * support.thr * 1000:.0f} mm?)", notes)

    t = time.perf_counter()
    labels = [assoc.labels[v.index] for v in views]
    objects = []
    for oid in progress(sorted(assoc.points), desc="fusing objects", total=len(assoc.points)):
        objects.append(build_object(oid, views, labels, intr, support, assoc.points[oid], cfg))
        if assoc.border.get(oid) and len(views) == 1:
            warn(f"object {oid} is cut by the image border; its shape is incomplete", notes)
        elif assoc.border.get(oid):
            objects[-1].extra["cut_in_first_view"] = True
    sup_model = build_support(views, labels, intr, support, objects, assoc.structure, cfg)
    timings["fuse"] = time.perf_counter() - t

    t = time.perf_counter()
    labeler.label(objects, LabelContext(scan, views, labels, cfg))
    timings["labels"] = time.perf_counter() - t
    for o in objects:
        o.extra["first_seen_view"] = int(assoc.first_seen.get(o.id, 0))

    h, w = intr.height, intr.width
    all_labels = np.zeros((scan.num_views, h, w), np.uint8)
    for v in views:
        all_labels[v.index] = assoc.labels[v.index].astype(np.uint8)
    timings["total"] = time.perf_counter() - t0
    config: dict[str, Any] = {
        "perception": cfg.cache_key(), "labeler": label_name, "used_views": [v.index for v in views],
        "scan_fingerprint": scan_fingerprint(scan), "support_thr": support.thr, "support_sigma": support.sigma,
        "support_surfaces": [s.height for s in support.surfaces], "warnings": notes,
    }
    return SceneModel(scan.root, intr, to_model @ scan.poses, objects, sup_model, all_labels,
                      support.plane.astype(np.float64), config, timings, to_model)


def _cache_matches(folder: Path, scan: Scan, cfg: PerceptionConfig) -> bool:
    try:
        meta = json.loads((folder / "model.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    c = meta.get("config", {})
    return c.get("perception") == json.loads(json.dumps(cfg.cache_key())) \
        and c.get("scan_fingerprint") == scan_fingerprint(scan)


def load_or_build(scan_root: Path, cfg: PerceptionConfig | None = None, rebuild: bool = False) -> SceneModel:
    """The cached SceneModel of a scan if it was built with the same config from the same data, else build it.

    The cache (``SCAN/scene_model/``) is written through an atomic folder swap, so an
    interrupted build leaves the previous cache (or none), never a broken one.
    """
    from dream2real.utils.io import atomic_output_dir

    cfg = cfg or PerceptionConfig()
    scan_root = Path(scan_root)
    scan = load_scan(scan_root)
    folder = scan_root / CACHE_DIR
    if not rebuild and folder.is_dir() and _cache_matches(folder, scan, cfg):
        try:
            model = SceneModel.load(folder, scan_root)
            model.config["cached"] = True
            return model
        except ScanError as exc:
            print(f"note: cached scene model unusable ({exc}); rebuilding", file=sys.stderr)
    model = build_scene_model(scan, cfg)
    with atomic_output_dir(folder, overwrite=True) as tmp:
        model.save(tmp)
        save_overview(model, scan, tmp / "overview.png")
    model.config["cached"] = False
    return model


_PALETTE = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                     [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
                     [0, 128, 128], [220, 190, 255], [170, 110, 40], [255, 250, 200], [128, 0, 0],
                     [170, 255, 195], [128, 128, 0], [255, 215, 180], [0, 0, 128], [128, 128, 128]], np.uint8)


def overview_image(model: SceneModel, rgb: np.ndarray):
    """The first view with each object's mask tinted and labelled (a PIL image)."""
    return draw_overview(rgb, model.labels[0], [(o.id, o.name) for o in model.objects])


def draw_overview(rgb: np.ndarray, lab: np.ndarray, names: list[tuple[int, str]]):
    """``rgb`` with the masks of label image ``lab`` tinted and captioned ``id: name``."""
    from PIL import Image, ImageDraw
    from scipy import ndimage

    img = rgb.astype(np.float32).copy()
    for oid, _ in names:
        m = lab == oid
        if not m.any():
            continue
        col = _PALETTE[(oid - 1) % len(_PALETTE)].astype(np.float32)
        img[m] = 0.45 * img[m] + 0.55 * col
        edge = m & ~ndimage.binary_erosion(m)
        img[edge] = col
    im = Image.fromarray(img.clip(0, 255).astype(np.uint8))
    draw = ImageDraw.Draw(im)
    for oid, name in names:
        m = lab == oid
        if not m.any():
            continue
        vs, us = np.nonzero(m)
        text = f"{oid}: {name}"
        x, y = int(us.mean()), int(vs.mean())
        bb = draw.textbbox((x, y), text)
        draw.rectangle((bb[0] - 1, bb[1] - 1, bb[2] + 1, bb[3] + 1), fill=(0, 0, 0))
        draw.text((x, y), text, fill=(255, 255, 255))
    return im


def save_overview(model: SceneModel, scan: Scan, path: Path) -> Path:
    overview_image(model, scan.rgb(0)).save(path)
    return path
