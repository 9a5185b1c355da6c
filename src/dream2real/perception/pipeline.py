"""Scan -> SceneModel: support, segmentation, association, fusion, labels; cached in ``SCAN/scene_model/``."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from dream2real.errors import ScanError, UserError
from dream2real.perception.config import PerceptionConfig, warn
from dream2real.perception.model import SceneModel
from dream2real.perception.names import apply_names, read_names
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
    from dream2real.perception.describe import describe_objects
    from dream2real.perception.fusion import build_object, build_support, stand_on_objects
    from dream2real.perception.geometry import (
        View,
        extend_table_hull,
        find_support,
        make_view,
        support_frame,
        transform_view,
    )
    from dream2real.perception.labels import LabelContext, make_labeler
    from dream2real.perception.segment import MIN_TOP, SEGMENTERS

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

    def read(i: int) -> tuple[View, float]:
        raw = scan.depth(i)
        return make_view(i, scan.rgb(i), raw, scan.poses[i], intr), float(np.mean(~(raw > 0)))

    views = []
    # views are independent: two threads decode and prepare them (PNG decoding and numpy's large array
    # operations release the GIL); map keeps the scan's order, so the result does not depend on the threads
    with ThreadPoolExecutor(max_workers=2 if len(idx) > 1 else 1) as pool:
        for v, holes in progress(pool.map(read, idx), desc="reading views", total=len(idx)):
            if holes > 0.5:
                warn(f"view {v.index}: {holes:.0%} of the depth image has no reading; its geometry will be "
                     "sparse", notes)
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
    extend_table_hull(views, support)
    timings["support"] = time.perf_counter() - t

    t = time.perf_counter()
    seg0 = segmenter.segment(views[0], support, intr)
    timings["segment"] = time.perf_counter() - t
    t = time.perf_counter()
    assoc = associate(views, support, seg0, intr, cfg, notes)
    timings["associate"] = time.perf_counter() - t
    if not assoc.points:
        warn("no objects found on the support surface (is the table empty, or are the objects flatter than "
             f"{MIN_TOP * support.thr * 1000:.0f} mm?)", notes)

    t = time.perf_counter()
    labels = [assoc.labels[v.index] for v in views]
    objects = []
    for oid in progress(sorted(assoc.points), desc="fusing objects", total=len(assoc.points)):
        objects.append(build_object(oid, views, labels, intr, support, assoc.points[oid], cfg))
        if assoc.border.get(oid) and len(views) == 1:
            warn(f"object {oid} is cut by the image border; its shape is incomplete", notes)
        elif assoc.border.get(oid):
            objects[-1].extra["cut_in_first_view"] = True
    stand_on_objects(objects, support)
    sup_model = build_support(views, labels, intr, support, objects, assoc.structure, cfg)
    timings["fuse"] = time.perf_counter() - t

    h, w = intr.height, intr.width
    all_labels = np.zeros((scan.num_views, h, w), np.uint8)
    for v in views:
        all_labels[v.index] = assoc.labels[v.index].astype(np.uint8)
    config: dict[str, Any] = {
        "perception": cfg.cache_key(), "labeler": label_name, "used_views": [v.index for v in views],
        "scan_fingerprint": scan_fingerprint(scan), "support_thr": support.thr, "support_sigma": support.sigma,
        "support_surfaces": [s.height for s in support.surfaces], "warnings": notes,
    }
    model = SceneModel(scan.root, intr, to_model @ scan.poses, objects, sup_model, all_labels,
                       support.plane.astype(np.float64), config, timings, to_model)

    t = time.perf_counter()
    descriptions = describe_objects(model)  # shape, colours, size, place: for every labeler
    for o in objects:
        if o.id in descriptions:
            o.extra["describe"] = descriptions[o.id].to_dict()
        o.extra["first_seen_view"] = int(assoc.first_seen.get(o.id, 0))
    timings["describe"] = time.perf_counter() - t
    t = time.perf_counter()
    labeler.label(objects, LabelContext(scan, views, labels, cfg, descriptions))
    timings["labels"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return model


ALT_DIR = "scene_models"  # models of the same scan built with other options, one folder per options hash


def _cached_meta(folder: Path) -> dict[str, Any] | None:
    try:
        return json.loads((folder / "model.json").read_text()).get("config", {})
    except (OSError, json.JSONDecodeError, AttributeError):
        return None


def _matches(meta: dict[str, Any] | None, fingerprint: str, cfg: PerceptionConfig | None) -> bool:
    """A cached model is of this scan's data (and, when ``cfg`` is given, of these options)."""
    if meta is None or meta.get("scan_fingerprint") != fingerprint:
        return False
    return cfg is None or meta.get("perception") == json.loads(json.dumps(cfg.cache_key()))


def cached_config(meta: dict[str, Any] | None) -> PerceptionConfig | None:
    """The options a cached model was built with, or None when they are not readable (an older format)."""
    from dream2real.utils.config import from_dict

    if not isinstance((meta or {}).get("perception"), dict):
        return None
    try:
        return from_dict(PerceptionConfig, meta["perception"])
    except (UserError, TypeError):
        return None


def _options_folder(scan_root: Path, cfg: PerceptionConfig) -> Path:
    key = hashlib.sha256(json.dumps(cfg.cache_key(), sort_keys=True).encode()).hexdigest()[:10]
    return scan_root / ALT_DIR / key


def _load(folder: Path, scan_root: Path) -> SceneModel | None:
    try:
        model = SceneModel.load(folder, scan_root)
    except ScanError as exc:
        print(f"note: cached scene model in {folder} unusable ({exc}); rebuilding", file=sys.stderr)
        return None
    model.config["cached"] = True
    model.config["folder"] = str(folder)
    apply_names(model, read_names(scan_root))
    return model


def _build(scan: Scan, cfg: PerceptionConfig, folder: Path) -> SceneModel:
    from dream2real.utils.io import atomic_output_dir

    model = build_scene_model(scan, cfg)
    apply_names(model, read_names(scan.root))  # the user's names outlive the model they were given in
    folder.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output_dir(folder, overwrite=True, owned=True) as tmp:
        model.save(tmp)
        save_overview(model, scan, tmp / "overview.png")
    model.config["cached"] = False
    model.config["folder"] = str(folder)
    return model


def load_or_build(scan_root: Path, cfg: PerceptionConfig | None = None, rebuild: bool = False) -> SceneModel:
    """The scan's perceived SceneModel: reused when it is there, built when it is not.

    - ``cfg`` None (the user asked for no particular perception options): the scan's model in
      ``SCAN/scene_model/``, whatever options built it; built with the defaults when there is none.
    - ``cfg`` given: the scan's model if it was built with these options; otherwise the model of these
      options is built (or reused) in ``SCAN/scene_models/<options hash>/``, saying so, and the scan's
      model is kept, never overwritten without a word.
    - ``rebuild``: build ``SCAN/scene_model/`` again (with ``cfg``, or the options it was built with).

    A model of data that has since changed (other images or poses) is rebuilt in place with its options.
    Caches are written through an atomic folder swap, so an interrupted build leaves the previous cache
    (or none), never a broken one.
    """
    scan_root = Path(scan_root)
    scan = load_scan(scan_root)
    main = scan_root / CACHE_DIR
    meta = _cached_meta(main) if main.is_dir() else None
    built_with = cached_config(meta)
    fingerprint = scan_fingerprint(scan)  # stats every image: once per call
    if rebuild or meta is None:
        return _build(scan, cfg or built_with or PerceptionConfig(), main)
    if _matches(meta, fingerprint, cfg):
        model = _load(main, scan_root)
        if model is not None:
            return model
        return _build(scan, cfg or built_with or PerceptionConfig(), main)
    if not _matches(meta, fingerprint, None):  # the scan's data changed since its model was built
        print(f"note: {scan_root} changed since its scene model was built; perceiving it again", file=sys.stderr)
        return _build(scan, cfg or built_with or PerceptionConfig(), main)
    assert cfg is not None  # the only case left: other options than the scan's model was built with
    alt = _options_folder(scan_root, cfg)
    alt_meta = _cached_meta(alt) if alt.is_dir() else None
    if _matches(alt_meta, fingerprint, cfg):
        model = _load(alt, scan_root)
        if model is not None:
            return model
    what = cfg.describe_changes(built_with) if built_with is not None else "other options"
    print(f"note: perceiving {scan_root} again with {what}; the scan's model in {main} was built with other "
          f"options and is kept (this one goes to {alt})", file=sys.stderr)
    return _build(scan, cfg, alt)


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
    import io

    from dream2real.utils.io import replace_file

    buf = io.BytesIO()
    overview_image(model, scan.rgb(0)).save(buf, format="PNG", compress_level=1)  # (a preview: fast, not small)
    replace_file(Path(path), buf.getvalue())  # `name` redraws it in a model folder in use
    return path
