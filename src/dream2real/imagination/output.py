"""Run folder: result.json, heatmap.png, best.png, topk.png, scores.npz and report.html."""

from __future__ import annotations

import html
import io
import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from dream2real.utils.io import atomic_output_dir


def heatmap_image(model, grid, smoothed: np.ndarray, valid: np.ndarray, best: int, width: int = 480) -> np.ndarray:
    """Top-down view of the scene (image down = -x, toward the robot; right = -y) with the best score
    over heights/orientations of each x-y cell overlaid; unscored valid cells take their nearest
    scored neighbour's value."""
    from scipy.ndimage import distance_transform_edt, grey_dilation

    lo, hi = grid.workspace.lo, grid.workspace.hi
    ext = hi[:2] - lo[:2]
    px = max(ext) / width  # metres per pixel
    H, W = int(np.ceil(ext[0] / px)) + 1, int(np.ceil(ext[1] / px)) + 1
    pts = np.concatenate([model.support.points, *[o.points for o in model.objects]])
    cols = np.concatenate([model.support.colors, *[o.colors for o in model.objects]])
    rows = np.rint((hi[0] - pts[:, 0]) / px).astype(int)
    cc = np.rint((hi[1] - pts[:, 1]) / px).astype(int)
    ok = (rows >= 0) & (rows < H) & (cc >= 0) & (cc < W)
    order = np.argsort(pts[ok, 2], kind="stable")  # higher points drawn last: a top-down z-buffer
    img = np.full((H, W, 3), 0.5, np.float32)
    filled = np.zeros((H, W), bool)
    img[rows[ok][order], cc[ok][order]] = cols[ok][order]
    filled[rows[ok][order], cc[ok][order]] = True
    for _ in range(3):  # close splat holes
        grown = np.stack([grey_dilation(np.where(filled, img[..., k], -1), size=3) for k in range(3)], -1)
        hole = ~filled & (grown[..., 0] >= 0)
        img[hole] = grown[hole]
        filled |= hole
    with np.errstate(all="ignore"):
        cell = np.nanmax(np.where(np.isnan(smoothed), -np.inf, smoothed), axis=(2, 3))
    cell[~np.isfinite(cell)] = np.nan
    any_valid = valid.any(axis=(2, 3))
    if np.any(~np.isnan(cell)):
        _, (ii, jj) = distance_transform_edt(np.isnan(cell), return_indices=True)
        cell = np.where(any_valid, cell[ii, jj], np.nan)
        v = cell[~np.isnan(cell)]
        lo_v, hi_v = float(v.min()), float(v.max())
        norm = (cell - lo_v) / (hi_v - lo_v if hi_v > lo_v else 1.0)
        X, Y = cell.shape
        dx = (grid.xs[-1] - grid.xs[0]) / max(X - 1, 1) or 1.0
        dy = (grid.ys[-1] - grid.ys[0]) / max(Y - 1, 1) or 1.0
        r, c = np.mgrid[0:H, 0:W]
        xw, yw = hi[0] - r * px, hi[1] - c * px
        i = np.clip(np.rint((xw - grid.xs[0]) / dx), 0, X - 1).astype(int)
        j = np.clip(np.rint((yw - grid.ys[0]) / dy), 0, Y - 1).astype(int)
        val = norm[i, j]
        m = ~np.isnan(val)
        import matplotlib

        cmap = matplotlib.colormaps["jet"]
        img[m] = 0.45 * img[m] + 0.55 * cmap(val[m])[:, :3]
    out = Image.fromarray((np.clip(img, 0, 1) * 255).astype(np.uint8))
    d = ImageDraw.Draw(out)
    bi, bj = (int(x[0]) for x in grid.unravel(np.array([best]))[:2])
    br, bc = (hi[0] - grid.xs[bi]) / px, (hi[1] - grid.ys[bj]) / px
    d.ellipse([bc - 7, br - 7, bc + 7, br + 7], outline=(255, 255, 255), width=3)
    d.line([bc - 10, br, bc + 10, br], fill=(0, 0, 0), width=1)
    d.line([bc, br - 10, bc, br + 10], fill=(0, 0, 0), width=1)
    return np.asarray(out)


def _tile(images: list[np.ndarray], labels: list[str], cols: int = 4) -> np.ndarray:
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    canvas = Image.new("RGB", (cols * w, rows * (h + 16)), (255, 255, 255))
    d = ImageDraw.Draw(canvas)
    for k, (im, lab) in enumerate(zip(images, labels, strict=True)):
        x, y = (k % cols) * w, (k // cols) * (h + 16)
        canvas.paste(Image.fromarray(im), (x, y + 16))
        d.text((x + 3, y + 2), lab, fill=(0, 0, 0))
    return np.asarray(canvas)


def _report(d: dict) -> str:
    g = d["goal"]
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{v:.3f} s</td></tr>" for k, v in d["timings"].items())
    counts = "".join(f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>" for k, v in d["counts"].items())
    task = d.get("task") or {}
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>dream2real imagine</title>
<style>body{{font-family:sans-serif;margin:2em}} img{{max-width:100%;border:1px solid #ccc}}
td{{padding:2px 10px}} .row{{display:flex;gap:2em;flex-wrap:wrap}}</style></head><body>
<h1>{html.escape(task.get("instruction", "imagined goal"))}</h1>
<p>Movable: <b>{html.escape(d["movable"]["name"])}</b> &middot; scorer <b>{html.escape(d["scorer"])}</b>
{html.escape(d.get("scorer_model") or "")} &middot; score {d["score"]:.4f}</p>
<p>Goal position {g["position"]} &middot; quaternion (x, y, z, w) {g["quaternion"]}</p>
<p>Goal caption: {html.escape(task.get("goal_caption", ""))} &middot; normalising caption:
{html.escape(task.get("normalising_caption", ""))}</p>
<div class="row"><div><h2>Scores (top-down)</h2><img src="heatmap.png"></div>
<div><h2>Best</h2><img src="best.png"></div></div>
<h2>Top {len(d["top"])}</h2><img src="topk.png">
<div class="row"><div><h2>Timings</h2><table>{rows}</table></div><div><h2>Poses</h2><table>{counts}</table></div></div>
<p><a href="result.json">result.json</a></p></body></html>
"""


FIGURES = ("heatmap.png", "best.png", "topk.png")


def _figure_files(result) -> dict[str, bytes]:
    """The run's figures as PNG files (rendering them if they are not yet)."""
    images = result.images
    labels = [f"#{k + 1} {t['score']:.3f}" for k, t in enumerate(result.top)]
    out = {}
    for name, arr in zip(FIGURES, (images["heatmap"], images["best"], _tile(images["topk"], labels)), strict=True):
        buf = io.BytesIO()
        Image.fromarray(arr).save(buf, format="PNG")
        out[name] = buf.getvalue()
    return out


def write_figures(result, out: Path) -> None:
    """Add the figures to a run folder written with ``figures=False`` (each file atomically)."""
    from dream2real.utils.io import replace_file

    for name, data in _figure_files(result).items():
        replace_file(Path(out) / name, data)


def write_run(result, out: Path, overwrite: bool = False, extra_files: dict[str, str] | None = None,
              figures: bool = True) -> Path:
    """Write the run folder atomically (a failure leaves nothing half-written); ``extra_files``: name -> text.
    ``figures=False`` leaves the figures to a later :func:`write_figures` (the demo renders them while the
    robot acts)."""
    out = Path(out)
    files = _figure_files(result) if figures else {}  # rendered first, so that their time is in the timings
    d = result.to_dict()
    with atomic_output_dir(out, overwrite) as tmp:
        (tmp / "result.json").write_text(json.dumps(d, indent=2) + "\n")
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        g = result.grid
        np.savez_compressed(tmp / "scores.npz", scores=result.scores, smoothed=result.smoothed, valid=result.valid,
                            xs=g.xs, ys=g.ys, zs=g.zs, rotations=g.rotations, low=g.low)
        (tmp / "report.html").write_text(_report(d))
        for name, text in (extra_files or {}).items():
            (tmp / name).write_text(text)
    return out
