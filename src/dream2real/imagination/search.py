"""Smoothing of score grids and the coarse-to-fine search for the best valid pose.

Smoothing (the paper's): a ``size`` x ``size`` Gaussian (sigma in grid cells) over x-y within each
(height, orientation) slice, as a normalised convolution over scored valid cells only, so invalid
or unscored poses neither contribute nor get a score.

Coarse-to-fine: score one representative per ``s`` x ``s`` block of every slice (the valid cell
nearest the block centre, so thin valid regions such as the inside of a box are never skipped),
then around the best few modes (more when there are many height/orientation slices) score 5 x 5
windows at strides s/2, s/4, ..., 1, and pick the best
smoothed cell whose 3 x 3 neighbourhood was scored completely.

Budgeted (``budget``: an image scorer, where every score costs a render and a network pass): the coarse level
scores one representative per block and height over all orientations together (the position matters more
to an image than the turn of the object), every orientation is then tried at the best few positions, and the
refinement windows around the best modes are sized so that the whole search stays within the budget.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import correlate

from dream2real.utils.progress import progress


def gaussian_kernel(size: int, sigma: float) -> np.ndarray:
    r = np.arange(size) - (size - 1) / 2
    k = np.exp(-0.5 * (r / sigma) ** 2)
    k2 = np.outer(k, k)
    return (k2 / k2.sum()).astype(np.float32)


def smooth(scores: np.ndarray, mask: np.ndarray, sigma: float = 0.7, size: int = 3) -> np.ndarray:
    """Normalised Gaussian smoothing over axes (0, 1) of (X, Y, ...) arrays; NaN outside ``mask``."""
    k = gaussian_kernel(size, sigma).reshape(size, size, *([1] * (scores.ndim - 2)))
    w = mask.astype(np.float32)
    s = np.where(mask, scores, 0).astype(np.float32)
    num = correlate(s, k, mode="constant")
    den = correlate(w, k, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mask, num / np.maximum(den, 1e-12), np.nan).astype(np.float32)


@dataclass
class SearchResult:
    scores: np.ndarray  # (X, Y, Z, O) float32, NaN where not scored
    smoothed: np.ndarray  # same, after smoothing (== scores when smoothing is off)
    scored: np.ndarray  # bool
    best: int  # flat index
    top: list[int]  # distinct alternatives (neighbours suppressed), for the figures
    levels: list[dict] = field(default_factory=list)
    # goal candidates for execution, best smoothed score first (only adjacent cells suppressed), so that
    # unreachable goals can be dropped before the final choice
    candidates: list[int] = field(default_factory=list)

    @property
    def n_scored(self) -> int:
        return int(self.scored.sum())


class _Evaluator:
    def __init__(self, valid: np.ndarray, score_fn: Callable[[np.ndarray], np.ndarray], batch: int,
                 show_progress: bool | None) -> None:
        self.valid = valid
        self.flat_valid = valid.reshape(-1)
        self.scores = np.full(valid.shape, np.nan, np.float32)
        self.flat_scores = self.scores.reshape(-1)
        self.scored = np.zeros(valid.shape, bool)
        self.flat_scored = self.scored.reshape(-1)
        self.fn = score_fn
        self.batch = batch
        self.show = show_progress

    def __call__(self, flat: np.ndarray, desc: str) -> int:
        flat = np.unique(np.asarray(flat, np.int64))
        flat = flat[self.flat_valid[flat] & ~self.flat_scored[flat]]
        if not len(flat):
            return 0
        chunks = [flat[s:s + self.batch] for s in range(0, len(flat), self.batch)]
        for ch in progress(chunks, desc=desc, total=len(chunks), enabled=self.show):
            self.flat_scores[ch] = np.asarray(self.fn(ch), np.float32)
            self.flat_scored[ch] = True
        return len(flat)


def _block_representatives(valid: np.ndarray, s: int) -> np.ndarray:
    """Flat indices of the valid cell nearest each s x s block's centre (one per block and slice)."""
    X, Y, Z, O = valid.shape
    bx, by = -(-X // s), -(-Y // s)
    pad = np.zeros((bx * s, by * s, Z, O), bool)
    pad[:X, :Y] = valid
    blocks = pad.reshape(bx, s, by, s, Z, O).transpose(0, 2, 4, 5, 1, 3).reshape(bx, by, Z, O, s * s)
    r = np.arange(s) - (s - 1) / 2
    d2 = (r[:, None] ** 2 + r[None, :] ** 2).reshape(-1)
    cost = np.where(blocks, d2, np.inf)
    k = cost.argmin(-1)
    ok = np.isfinite(np.take_along_axis(cost, k[..., None], -1)[..., 0])
    ib, jb, zz, oo = np.nonzero(ok)
    kk = k[ok]
    i = ib * s + kk // s
    j = jb * s + kk % s
    return np.ravel_multi_index((i, j, zz, oo), valid.shape)


def _collapsed_representatives(valid: np.ndarray, s: int) -> np.ndarray:
    """Like :func:`_block_representatives` with the orientations taken together: one cell per s x s block and
    height, the valid cell nearest the block centre. Its orientation varies from block to block (the first valid
    one from a start that steps through the orientations), so that every orientation is seen somewhere in the
    scene at the coarse level and one that scores best (an upright bottle) shows where it does."""
    O = valid.shape[3]
    any_o = valid.any(axis=3)
    reps = _block_representatives(any_o[..., None], s)
    i, j, z, _ = np.unravel_index(reps, (*any_o.shape, 1))
    start = (i // s * 5 + j // s * 3 + z) % O  # steps of 5 and 3 (co-prime to most orientation counts)
    order = (start[:, None] + np.arange(O)[None]) % O
    o = order[np.arange(len(i)), valid[i[:, None], j[:, None], z[:, None], order].argmax(-1)]
    return np.ravel_multi_index((i, j, z, o), valid.shape)


def _columns_at(valid: np.ndarray, cells: list[tuple[int, ...]]) -> list[np.ndarray]:
    """For each of ``cells``, the flat indices of the valid cells at its x-y position: every orientation, at the
    heights where each rests (an object turned over or laid down rests at another height)."""
    out = []
    for c in cells:  # a few modes: the work per mode is vectorised
        z, o = np.nonzero(valid[c[0], c[1]])
        out.append(np.ravel_multi_index((np.full(len(z), c[0]), np.full(len(z), c[1]), z, o), valid.shape))
    return out


def _modes(values: np.ndarray, n: int, radius: int, pool: int = 256) -> list[tuple[int, ...]]:
    """Up to n best cells, suppressing others within ``radius`` cells in x-y of the same slice."""
    flat = values.reshape(-1)
    ok = np.nonzero(~np.isnan(flat))[0]
    if not len(ok):
        return []
    order = ok[np.argsort(-flat[ok], kind="stable")[:pool]]
    picked: list[tuple[int, ...]] = []
    for f in order:  # at most `pool` items: a short greedy non-maximum suppression
        c = np.unravel_index(f, values.shape)
        if all(not (c[2] == p[2] and c[3] == p[3] and abs(c[0] - p[0]) <= radius and abs(c[1] - p[1]) <= radius)
               for p in picked):
            picked.append(tuple(int(x) for x in c))
            if len(picked) >= n:
                break
    return picked


def _window(shape, centre, stride: int, half: int = 2) -> np.ndarray:
    X, Y = shape[0], shape[1]
    i = np.clip(centre[0] + stride * np.arange(-half, half + 1), 0, X - 1)
    j = np.clip(centre[1] + stride * np.arange(-half, half + 1), 0, Y - 1)
    ii, jj = np.meshgrid(i, j, indexing="ij")
    return np.ravel_multi_index((ii.reshape(-1), jj.reshape(-1), np.full(ii.size, centre[2]),
                                 np.full(ii.size, centre[3])), shape)


def _finalise(ev: _Evaluator, do_smooth: bool, sigma: float, size: int, top_k: int, levels: list[dict],
              n_candidates: int = 0) -> SearchResult:
    sm = smooth(ev.scores, ev.scored, sigma, size) if do_smooth else ev.scores.copy()
    nb = np.ones((3, 3, 1, 1), np.float32)
    complete = ev.scored & (correlate(ev.valid.astype(np.float32), nb, mode="constant")
                            <= correlate(ev.scored.astype(np.float32), nb, mode="constant") + 0.5)
    pick = np.where(complete, sm, np.nan)
    if np.all(np.isnan(pick)):
        pick = sm
    best = int(np.nanargmax(pick))
    # distinct alternatives for the top-k figure: suppress neighbours within ~5% of the grid's width
    radius = max(2, sm.shape[0] // 20)
    top = [int(np.ravel_multi_index(c, sm.shape)) for c in _modes(pick, top_k, radius=radius)]
    if best not in top:
        top = [best, *top][:top_k]
    cands = [int(np.ravel_multi_index(c, sm.shape))
             for c in _modes(pick, n_candidates, radius=1, pool=8 * n_candidates)]
    cands = [best, *[c for c in cands if c != best]][:max(1, n_candidates)] if n_candidates else []
    return SearchResult(ev.scores, sm, ev.scored, best, top, levels, cands)


def search(valid: np.ndarray, score_fn: Callable[[np.ndarray], np.ndarray], *, coarse_to_fine: bool = True,
           smoothing: bool = True, sigma: float = 0.7, size: int = 3, stride: int = 0, modes: int = 6,
           fraction: float = 0.04, batch: int = 256, top_k: int = 8, candidates: int = 0,
           show_progress: bool | None = None, heights: int | None = None, budget: int = 0) -> SearchResult:
    """Score valid cells of ``valid`` (X, Y, Z, O) with ``score_fn(flat_indices)`` and pick the best.

    ``budget`` > 0: score at most about this many cells (the budgeted search described above).

    ``heights``: the number of heights the coarse budget and the number of refined modes are sized for (default
    Z): heights added only to bring floors within reach hold few extra placements and need no extra budget.
    """
    ev = _Evaluator(valid, score_fn, batch, show_progress)
    n_valid = int(valid.sum())
    nz = valid.shape[2] if heights is None else min(valid.shape[2], heights)
    levels: list[dict] = []
    if not coarse_to_fine or n_valid <= 64 or (budget and n_valid <= budget):
        levels.append({"stride": 1, "scored": ev(np.nonzero(valid.reshape(-1))[0], "scoring (dense)")})
        return _finalise(ev, smoothing, sigma, size, top_k, levels, candidates)
    if budget:
        return _budgeted(ev, valid, budget, stride, modes, smoothing, sigma, size, top_k, levels, candidates)
    if stride <= 0:
        budget = 0.5 * fraction * valid.size * nz / valid.shape[2]
        stride = 2
        while stride < 64 and len(_block_representatives(valid, stride)) > budget:
            stride *= 2
    reps = _block_representatives(valid, stride)
    # many (height, orientation) slices (6-DoF grids) hold many separate modes: refine more of them
    modes = modes * max(1, int(round(np.sqrt(nz * valid.shape[3] / 8))))
    levels.append({"stride": stride, "scored": ev(reps, f"scoring (coarse, stride {stride})")})
    st = stride
    while True:
        nxt = max(st // 2, 1)
        cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
        cells = [_window(valid.shape, m, nxt) for m in _modes(cur, modes, radius=2 * nxt)]
        n = ev(np.concatenate(cells), f"scoring (refine, stride {nxt})") if cells else 0
        levels.append({"stride": nxt, "scored": n})
        st = nxt
        if st == 1:
            break
    # polish: the best mode may have moved to an edge of its stride-1 window
    cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
    cells = [_window(valid.shape, m, 1) for m in _modes(cur, max(2, modes // 2), radius=2)]
    levels.append({"stride": 1, "scored": ev(np.concatenate(cells), "scoring (polish)") if cells else 0})
    return _finalise(ev, smoothing, sigma, size, top_k, levels, candidates)


def _budgeted(ev: _Evaluator, valid: np.ndarray, budget: int, stride: int, modes: int, smoothing: bool,
              sigma: float, size: int, top_k: int, levels: list[dict], candidates: int) -> SearchResult:
    """The budgeted search: about half the budget for the coarse level (orientations together), the rest for
    every orientation at the best positions and the refinement windows (5 x 5 cells per mode and level)."""
    if stride <= 0:
        stride = 2
        while stride < 64 and len(_collapsed_representatives(valid, stride)) > budget // 2:
            stride *= 2
    reps = _collapsed_representatives(valid, stride)
    levels.append({"stride": stride, "scored": ev(reps, f"scoring (coarse, stride {stride}, orientations together)")})
    steps = max(1, int(np.log2(stride)))  # refinement levels: stride/2, ..., 1, then the polish
    # more slices hold more separate modes (as in search): at most this many, as far as the budget pays
    cap = modes * max(1, int(round(np.sqrt(valid.shape[2] * valid.shape[3] / 8))))
    cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
    left = max(0, budget - int(ev.flat_scored.sum()))
    # half of what is left: every orientation (and the height it rests at) at the best positions
    levels.append({"stride": stride, "scored": _sweep_columns(ev, cur, cap, stride, left // 2)})
    # the rest: 5 x 5 windows per mode and level
    left = max(0, budget - int(ev.flat_scored.sum()))
    m = int(np.clip(left // (25 * (steps + 1)), 1, cap))
    st = stride
    while st > 1:
        st //= 2
        cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
        cells = [_window(valid.shape, c, st) for c in _modes(cur, m, radius=2 * st)]
        levels.append({"stride": st, "scored": ev(np.concatenate(cells), f"scoring (refine, stride {st})")
                       if cells else 0})
    # every orientation around the refined modes, a cell either side (the best turn may rest a cell away, on a
    # narrow ridge such as the front row of a shelf level), with what is left but the polish; then the polish
    cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
    left = max(0, budget - int(ev.flat_scored.sum()) - 25 * max(1, m // 2))
    levels.append({"stride": 1, "scored": _sweep_columns(ev, cur, max(1, m // 2), 1, left, around=1)})
    cur = smooth(ev.scores, ev.scored, sigma, size) if smoothing else ev.scores
    cells = [_window(valid.shape, c, 1) for c in _modes(cur, max(1, m // 2), radius=2)]
    levels.append({"stride": 1, "scored": ev(np.concatenate(cells), "scoring (polish)") if cells else 0})
    return _finalise(ev, smoothing, sigma, size, top_k, levels, candidates)


def _sweep_columns(ev: _Evaluator, cur: np.ndarray, n: int, radius: int, spend: int, around: int = 0) -> int:
    """Score every orientation at the x-y positions of the best ``n`` modes of ``cur`` (and those within
    ``around`` cells of them), best mode first, as far as ``spend`` poses pay for (always the best position)."""
    X, Y = cur.shape[:2]
    r = np.arange(-around, around + 1)
    near = sorted(((a, b) for a in r for b in r), key=lambda d: (abs(d[0]) + abs(d[1]), d))  # the centre first
    cells = [(c[0] + a, c[1] + b) for c in _modes(cur, n, radius=radius) for a, b in near
             if 0 <= c[0] + a < X and 0 <= c[1] + b < Y]
    cols, spent = [], 0
    for col in _columns_at(ev.valid, cells):
        if cols and spent + len(col) > spend:
            break
        cols.append(col)
        spent += len(col)
    return ev(np.concatenate(cols), "scoring (every orientation at the best positions)") if cols else 0
