"""SceneModel + TaskSpec -> the best physically valid goal pose (see docs/IMAGINATION.md)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dream2real.errors import UserError
from dream2real.imagination.config import ImagineConfig
from dream2real.imagination.poses import CandidateGrid, build_grid, quaternion_xyzw, solid_points
from dream2real.imagination.scorers import SCORERS, ScoringContext
from dream2real.imagination.search import search
from dream2real.imagination.validity import ValidityResult, check_grid


class NoValidPoseError(UserError):
    """No candidate pose passed the physical checks."""


@dataclass(kw_only=True)
class ImagineResult:
    movable_id: int
    movable_name: str
    goal_transform: np.ndarray  # (4, 4) pose of the object frame (origin at the scanned centroid, world axes)
    goal_motion: np.ndarray  # (4, 4) world-frame transform taking the scanned object to the goal
    goal_position: np.ndarray  # (3,)
    goal_quaternion: np.ndarray  # (4,) x, y, z, w
    score: float  # smoothed score of the chosen pose
    raw_score: float
    scorer: str
    scorer_model: str | None
    timings: dict[str, float]
    counts: dict[str, int]
    grid: CandidateGrid
    valid: np.ndarray  # (X, Y, Z, O) bool
    scores: np.ndarray  # (X, Y, Z, O) float32, NaN where not scored
    smoothed: np.ndarray
    best_index: tuple[int, int, int, int]
    top: list[dict[str, Any]]
    search_levels: list[dict] = field(default_factory=list)
    validity: dict[str, Any] = field(default_factory=dict)
    task: Any = None
    config: ImagineConfig | None = None
    notes: list[str] = field(default_factory=list)
    candidates: list[dict[str, Any]] = field(default_factory=list)  # goal candidates for execution, best first
    scan_to_model: np.ndarray | None = None  # the SceneModel's frame (see SceneModel.scan_to_model)
    render_figures: Callable[[], dict[str, Any]] | None = field(default=None, repr=False)
    _images: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def images(self) -> dict[str, Any]:
        """The figures, "best", "topk" (list) and "heatmap" (uint8 HxWx3), rendered on first use: a caller that
        wants only the goal (the benchmark, execution) does not pay for them. Their time is ``timings["figures"]``,
        not part of ``timings["total"]`` (instruction to goal)."""
        if self._images is None:
            t = time.perf_counter()
            self._images = self.render_figures() if self.render_figures else {}
            self.timings["figures"] = time.perf_counter() - t
        return self._images

    def to_dict(self) -> dict[str, Any]:
        r = lambda a, n=6: np.round(np.asarray(a, float), n).tolist()  # noqa: E731
        return {
            "movable": {"id": self.movable_id, "name": self.movable_name},
            "goal": {
                "position": r(self.goal_position), "quaternion": r(self.goal_quaternion, 8),
                "transform": r(self.goal_transform), "motion": r(self.goal_motion),
                "frame": "world (z up, metres); pose of the movable's object frame: origin at its scanned "
                         "centroid, axes of the world. motion = transform @ inv(scanned pose) maps scanned "
                         "points to their goal positions",
                "scanned_centroid": r(self.grid.centroid),
                "grid_index": list(self.best_index),
                **self._scan_frame(r),
            },
            "score": float(self.score), "raw_score": float(self.raw_score),
            "scorer": self.scorer, "scorer_model": self.scorer_model,
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "counts": self.counts,
            "grid": {"shape": list(self.grid.shape), "workspace": self.grid.workspace.to_dict(),
                     "orientations": len(self.grid.rotations)},
            "search": self.search_levels, "validity": self.validity,
            "top": self.top,
            "candidates": self.candidates,
            "task": self.task.to_dict() if hasattr(self.task, "to_dict") else None,
            "config": self.config.to_dict() if self.config else None,
            "notes": self.notes,
        }


    def _scan_frame(self, r) -> dict[str, Any]:
        """The goal in the scan's own world frame, when the model was built in a support-aligned one."""
        S = self.scan_to_model
        if S is None or np.allclose(S, np.eye(4)):
            return {}
        Si = np.linalg.inv(S)
        return {"scan_frame": {
            "transform": r(Si @ self.goal_transform), "motion": r(Si @ self.goal_motion @ S),
            "scan_to_model": r(S, 8),
            "frame": "the scan's world frame (its poses.txt); the fields above are in the scene model's "
                     "support-aligned frame (z up from the table): transform = inv(scan_to_model) @ transform, "
                     "motion = inv(scan_to_model) @ motion @ scan_to_model"}}


def _visible(task, cfg: ImagineConfig) -> list[int]:
    ids = [i for i in task.relevant if i != task.movable]
    if cfg.render.show_distractors:
        ids += [i for i in task.distractors if i != task.movable and i not in ids]
    return ids


def lowest_of_stacks(valid: np.ndarray) -> np.ndarray:
    """The valid poses whose next lower height (same x, y, orientation) is not valid: the others hover a height
    step or more above a support within reach (the gap exceeds the step), the same placement as the one below,
    which :func:`settle` would lower them to. Scoring only these keeps the cost of finer heights down."""
    out = valid.copy()
    out[:, :, 1:] &= ~valid[:, :, :-1]
    return out


def settle(model, movable, grid: CandidateGrid, cfg: ImagineConfig, T: np.ndarray, k: int,
           step: float = 0.001) -> float:
    """How far the chosen pose (at height index ``k``) can be lowered, at most to the next lower grid height,
    and stay physically valid.

    The height grid is coarse (about 1 cm on the shelf, 2-3 cm on tabletops), so the lowest valid height of a
    column can hover up to a step above its support (a bowl's floor); this checks poses ``step`` apart below
    it with the per-point check (:func:`check_poses`, the same definitions) and returns the largest drop
    reached without an invalid pose or a contact (the object's solid inside the background's surface). The
    solid (:func:`.poses.solid_points`) reaches the unseen underside of an object resting as scanned, so
    that one settles too without sinking into its support.
    """
    from dream2real.imagination.validity import check_poses

    if len(grid.zs) < 2 or k < 1:  # never below the grid's lowest height (just above the support plane)
        return 0.0
    dz = float(grid.zs[k] - grid.zs[k - 1])
    n = int(np.floor(dz / step + 1e-9))
    if n < 1:
        return 0.0
    drops = step * np.arange(1, n + 1)
    trans = np.repeat(T[None, :3, 3], n, axis=0)
    trans[:, 2] -= drops
    rots = np.repeat(T[None, :3, :3], n, axis=0)
    ok = check_poses(model, movable, rots, trans, cfg)["valid"]
    # stop at the first contact: the object's points reach the background (it rests there)
    from dream2real.imagination.validity import background_union

    fld = background_union(model, movable.id)
    q = (solid_points(movable) - movable.centroid).astype(np.float32) @ T[:3, :3].T.astype(np.float32)
    # every drop at once (one field query, n x points), then cut at the first contact
    inside = fld.query((q[None] + trans[:, None].astype(np.float32)).reshape(-1, 3)).reshape(n, -1).min(1) < 0
    if inside.any():
        ok[int(np.argmax(inside)):] = False
    bad = np.nonzero(~ok)[0]
    last = (bad[0] if len(bad) else n) - 1
    return float(drops[last]) if last >= 0 else 0.0


def _balanced_choice(model, movable, grid: CandidateGrid, cfg: ImagineConfig, res) -> tuple[int, set[int]]:
    """The best-scoring of the search's best pose and its goal candidates that stands (its centre of mass over
    what it rests on), and the candidates that would tip over. When none stands, the best pose is kept."""
    from dream2real.imagination.validity import balanced

    order = [res.best, *(f for f in res.candidates if f != res.best)]
    P = grid.poses(np.array(order))
    ok = balanced(model, movable, P[:, :3, :3], P[:, :3, 3], cfg)
    tipping = {f for f, good in zip(order, ok, strict=True) if not good}
    if not ok.any():
        return res.best, set()
    score = res.smoothed.reshape(-1)
    return max((f for f, good in zip(order, ok, strict=True) if good), key=lambda f: float(score[f])), tipping


def refine(model, movable, grid: CandidateGrid, cfg: ImagineConfig, ctx: ScoringContext, scorer, best: int,
           score: float) -> np.ndarray:
    """The x-y shift (3,) within half a grid cell that most raises the best pose's score and keeps it valid."""
    from dream2real.imagination.validity import check_poses

    n = cfg.search.refine
    i, j, k, o = (int(v[0]) for v in grid.unravel(np.array([best])))
    dx = float(grid.xs[1] - grid.xs[0]) if len(grid.xs) > 1 else 0.0
    dy = float(grid.ys[1] - grid.ys[0]) if len(grid.ys) > 1 else 0.0
    u = np.linspace(-0.5, 0.5, n)
    off = np.array([[a * dx, b * dy, 0.0] for a in u for b in u])
    t0 = grid.translations(np.array([best]))[0]
    trans = t0 + off
    oo = np.full(len(off), o)
    s = np.asarray(scorer.score_at(ctx, trans, oo), float)
    order = np.argsort(-s, kind="stable")
    better = [m for m in order[:12] if s[m] > score + 1e-9]
    if not better:
        return np.zeros(3)
    rots = np.repeat(grid.rotations[o][None], len(better), 0)
    ok = check_poses(model, movable, rots, trans[better], cfg)["valid"]
    if cfg.validity.balance and ok.any():
        # a shift toward an edge can leave the pose supported but its centre of mass past what bears it: a pose
        # that stands keeps standing (one that does not, kept because none stands, is shifted as before)
        from dream2real.imagination.validity import balanced

        idx = np.flatnonzero(ok)
        both = balanced(model, movable, np.repeat(rots[:1], len(idx) + 1, 0),
                        np.concatenate([t0[None], trans[np.asarray(better)[idx]]]), cfg)
        if both[0]:
            ok[idx] = both[1:]
    for m, v in zip(better, ok, strict=True):
        if v:
            return off[m]
    return np.zeros(3)


def imagine(model, task, cfg: ImagineConfig | None = None, show_progress: bool | None = None) -> ImagineResult:
    """Find the best goal pose of ``task.movable`` in ``model`` (deterministic for a given seed)."""
    cfg = cfg or ImagineConfig()
    timings: dict[str, float] = {}
    t = time.perf_counter()
    try:
        movable = model.object(task.movable)
    except KeyError:
        raise UserError(f"the task's movable object id {task.movable} is not in the scene model "
                        f"(objects: {', '.join(f'{o.id} {o.name}' for o in model.objects)})") from None
    for i in [*task.relevant, *(r for c in (getattr(task, "constraints", None) or []) for r in c.references),
              *(task.relation.references if task.relation else [])]:
        if i != task.movable and all(o.id != i for o in model.objects):
            raise UserError(f"the task refers to object id {i} which is not in the scene model")
    grid = build_grid(model, movable, cfg, task)
    timings["grid"] = time.perf_counter() - t

    t = time.perf_counter()
    vres: ValidityResult = check_grid(model, movable, grid, cfg, show_progress)
    timings["validity"] = time.perf_counter() - t
    counts = vres.counts()
    if counts["valid"] == 0:
        raise NoValidPoseError(f"no physically valid pose for the {movable.name} in the workspace "
                               f"{grid.workspace.to_dict()['min'][:2]}..{grid.workspace.to_dict()['max'][:2]}: "
                               f"{vres.why_none()}")

    resting = lowest_of_stacks(vres.valid)
    counts["resting"] = int(resting.sum())
    t = time.perf_counter()
    ctx = ScoringContext(model, task, grid, cfg, resting)
    scorer = SCORERS.create(cfg.scorer, ctx)
    timings["scorer_load"] = time.perf_counter() - t
    size = cfg.render.size or getattr(scorer, "input_size", 0) or 224

    renderers: list = []

    def renderer():  # set up only when something renders (a scorer that needs images, or the figures)
        if not renderers:
            from dream2real.imagination.render import PointRenderer

            renderers.append(PointRenderer(model, movable.id, _visible(task, cfg), size, cfg.render.views,
                                           cfg.render.visual_model, getattr(scorer, "device", "cpu")))
        return renderers[0]

    if scorer.needs_images:
        t = time.perf_counter()
        renderer()
        timings["render_setup"] = time.perf_counter() - t
    acc = {"render": 0.0, "score": 0.0}

    def score_fn(flat: np.ndarray) -> np.ndarray:
        images = None
        if scorer.needs_images:
            t0 = time.perf_counter()
            images = renderer().render(grid.poses(flat))
            acc["render"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        s = scorer.score(ctx, flat, images)
        acc["score"] += time.perf_counter() - t0
        return s

    t = time.perf_counter()
    batch = cfg.clip.batch_size if scorer.needs_images else 65536
    sc = cfg.search
    res = search(resting, score_fn, coarse_to_fine=sc.coarse_to_fine, smoothing=sc.smoothing, sigma=sc.smooth_sigma,
                 size=sc.smooth_size, stride=sc.stride, modes=sc.modes, fraction=sc.fraction, batch=batch,
                 top_k=cfg.top_k, candidates=cfg.goal_candidates,
                 show_progress=show_progress, heights=cfg.grid[2],
                 budget=sc.image_budget if scorer.needs_images else 0)
    total = time.perf_counter() - t
    timings["render"] = acc["render"]
    timings["score"] = acc["score"]
    timings["search"] = total - acc["render"] - acc["score"]

    best = res.best
    notes: list[str] = []
    tipping: set[int] = set()
    if cfg.validity.balance:
        t = time.perf_counter()
        best, tipping = _balanced_choice(model, movable, grid, cfg, res)
        timings["balance"] = time.perf_counter() - t
        if best != res.best:
            notes.append("the best-scoring pose would tip over (its centre of mass is not over what it rests on): "
                         "took the best one that stands")
    T = grid.poses(np.array([best]))[0]
    M = grid.motions(np.array([best]))[0]
    if sc.refine > 1 and hasattr(scorer, "score_at"):
        t = time.perf_counter()
        shift = refine(model, movable, grid, cfg, ctx, scorer, best, float(res.scores.reshape(-1)[best]))
        timings["refine"] = time.perf_counter() - t
        if np.any(shift):
            T[:3, 3] += shift
            M[:3, 3] += shift
            notes.append(f"refined {np.linalg.norm(shift) * 1000:.0f} mm between grid points")
    if cfg.validity.settle:
        t = time.perf_counter()
        drop = settle(model, movable, grid, cfg, T, int(grid.unravel(np.array([best]))[2][0]))
        timings["settle"] = time.perf_counter() - t
        if drop > 0:
            T[2, 3] -= drop
            M[2, 3] -= drop
            notes.append(f"settled {drop * 1000:.0f} mm down onto its support")
    counts["scored"] = res.n_scored
    counts["rendered"] = res.n_scored if scorer.needs_images else 0
    def entry(f: int) -> dict[str, Any]:
        P = T if f == best else grid.poses(np.array([f]))[0]  # the chosen goal as settled
        return {"position": np.round(P[:3, 3], 6).tolist(),
                "quaternion": np.round(quaternion_xyzw(P[:3, :3]), 8).tolist(),
                "score": float(res.smoothed.reshape(-1)[f]), "raw_score": float(res.scores.reshape(-1)[f]),
                "grid_index": [int(x[0]) for x in grid.unravel(np.array([f]))]}

    top = [entry(f) for f in res.top]
    # the chosen goal first, then the others that stand (execution tries them in this order)
    candidates = [entry(f) for f in [best, *(f for f in res.candidates if f != best)] if f not in tipping]

    timings["total"] = sum(timings.values())

    def figures() -> dict[str, Any]:
        from dream2real.imagination.output import heatmap_image

        # the chosen goal is one of the top poses unless balance passed over those before it
        shown = list(res.top) if best in res.top else [*res.top, best]
        ims = renderer().render(grid.poses(np.array(shown)))[:, 0].permute(0, 2, 3, 1).cpu().numpy()
        return {"best": ims[shown.index(best)], "topk": list(ims[:len(res.top)]),
                "heatmap": heatmap_image(model, grid, res.smoothed, vres.valid, best)}
    return ImagineResult(
        movable_id=movable.id, movable_name=movable.name, goal_transform=T, goal_motion=M,
        goal_position=T[:3, 3].copy(), goal_quaternion=quaternion_xyzw(T[:3, :3]),
        score=float(res.smoothed.reshape(-1)[best]), raw_score=float(res.scores.reshape(-1)[best]),
        scorer=scorer.name, scorer_model=getattr(scorer, "model_name", None), timings=timings, counts=counts,
        grid=grid, valid=vres.valid, scores=res.scores, smoothed=res.smoothed,
        best_index=tuple(int(x[0]) for x in grid.unravel(np.array([best]))), top=top, render_figures=figures,
        search_levels=res.levels,
        validity={"voxel": [round(float(v), 6) for v in vres.voxel], "lattice": list(vres.lattice_shape),
                  "seconds": {k: round(v, 4) for k, v in vres.seconds.items()}},
        task=task, config=cfg, notes=notes, candidates=candidates,
        scan_to_model=np.asarray(getattr(model, "scan_to_model", np.eye(4)), float))
