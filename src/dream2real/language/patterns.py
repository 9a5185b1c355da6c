"""Pattern kinds and membership: which of a pattern's like objects actually form it, by position."""

from __future__ import annotations

import numpy as np

from dream2real.language.objects import ObjectInfo

_KIND_TEXT = {"row": "row", "triangle": "triangle", "x_shape": "X", "pattern": "pattern"}


def pattern_members(objs: list[ObjectInfo], link: float = 1.6, bridge: float = 2.2) -> list[int]:
    """The objects that form the pattern, by where they are: loose look-alikes lying apart are left out.

    Single-linkage clusters of centroids at ``link`` x the median nearest-neighbour
    spacing give the tightly packed pattern (the largest cluster). A cluster at
    least half its size within ``bridge`` x the spacing is the other piece of a
    pattern split by its gap and joins it; smaller groups lying apart (loose
    look-alikes, distractor pairs) do not. Without centroids for all of them,
    every object is a member.
    """
    ids = [o.id for o in objs]
    if len(objs) < 4 or any(o.centroid is None for o in objs):
        return ids
    pts = np.array([o.centroid for o in objs], dtype=float)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    spacing = float(np.median(d.min(axis=1)))
    if not np.isfinite(spacing) or spacing <= 1e-6:
        return ids
    labels = _clusters(d, link * spacing)
    sizes = np.bincount(labels)
    main = int(np.argmax(sizes))
    keep = labels == main
    for c in range(len(sizes)):
        if c != main and sizes[c] >= max(2, sizes[main] / 2) and \
                d[np.ix_(labels == c, keep)].min() <= bridge * spacing:
            keep |= labels == c
    if keep.sum() < 2:
        return ids
    return [i for i, k in zip(ids, keep, strict=True) if k]


def _clusters(d: np.ndarray, threshold: float) -> np.ndarray:
    """Connected components of the graph "closer than threshold"."""
    n = len(d)
    labels = -np.ones(n, dtype=int)
    current = 0
    for start in range(n):
        if labels[start] >= 0:
            continue
        stack = [start]
        labels[start] = current
        while stack:
            i = stack.pop()
            for j in np.nonzero((d[i] <= threshold) & (labels < 0))[0]:
                labels[j] = current
                stack.append(int(j))
        current += 1
    return labels
