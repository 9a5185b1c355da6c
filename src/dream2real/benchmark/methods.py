"""Methods (Dream2Real and the paper's ablations) as named configs, crossed with perception and scorer.

A *variant* is one cell of the grid: ``method x perception x scorer``. A method
is a set of overrides of :class:`dream2real.imagination.config.ImagineConfig`
(and, for D2R-One-View, of the perception config); perception choices are sets
of :class:`dream2real.perception.config.PerceptionConfig` fields. Both are
registries, so a user can add their own (``METHODS.register("mine")``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from dream2real.errors import UserError
from dream2real.registry import Registry


@dataclass(frozen=True)
class MethodConfig:
    name: str
    description: str
    imagine: dict[str, Any] = field(default_factory=dict, hash=False)  # ImagineConfig dotted-path overrides
    perception: dict[str, Any] = field(default_factory=dict, hash=False)  # PerceptionConfig dotted-path overrides
    scorer: str | None = None  # forced scorer (Physics-Only: random); None = the variant's scorer
    # a back-end that predicts the goal without imagination (DALL-E-Bot); None = Dream2Real's imagine()
    predictor: Callable[..., Any] | None = field(default=None, hash=False, compare=False)
    # raises a UserError when the method cannot run here (missing back-end), before any work starts
    check: Callable[[], None] | None = field(default=None, hash=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "imagine": self.imagine,
                "perception": self.perception, "scorer": self.scorer,
                "predictor": getattr(self.predictor, "__name__", None)}


METHODS: Registry[MethodConfig] = Registry("benchmark method")


def _method(cfg: MethodConfig) -> None:
    METHODS.register(cfg.name)(lambda: cfg)


_method(MethodConfig("d2r", "Dream2Real: imagine, render, score (goal / normalising caption), smooth"))
_method(MethodConfig("physics-only", "Physics-Only: a random physically valid pose", scorer="random"))
_method(MethodConfig("d2r-distract", "D2R-Distract: distractors are shown in the renders",
                     imagine={"render.show_distractors": True}))
_method(MethodConfig("d2r-no-norm", "D2R-No-Norm: no normalising caption", imagine={"use_norm": False}))
_method(MethodConfig("d2r-vis-prior", "D2R-Vis-Prior: the normalising caption is used as the goal caption",
                     imagine={"vis_prior": True}))
_method(MethodConfig("d2r-one-view", "D2R-One-View: the first view only, as a coloured point cloud",
                     imagine={"render.visual_model": "one_view"}, perception={"one_view": True}))
_method(MethodConfig("d2r-no-smooth", "D2R-No-Smooth: the score grid is not smoothed",
                     imagine={"search.smoothing": False}))


def dalle_bot_predictor(*args: Any, **kwargs: Any) -> Any:
    """DALL-E-Bot (predictive baseline): generate a goal image from the caption, then match the scene to it.

    Plug-in point: it needs a text-to-image model, which this toolkit does not ship.
    Register a method whose ``predictor(model, task, cfg, seed) -> ImagineResult`` calls
    your back-end (see docs/BENCHMARK.md, "Adding a method").
    """
    raise UserError("method 'dalle-bot' needs a text-to-image back-end, which is not installed; "
                    "see docs/BENCHMARK.md ('DALL-E-Bot') for how to plug one in")


_method(MethodConfig("dalle-bot", "DALL-E-Bot: predictive baseline (needs a text-to-image back-end; plug-in)",
                     predictor=dalle_bot_predictor, check=dalle_bot_predictor))

# Perception choices: the offline one (geometric segmentation + the simulator's labels, privileged),
# the learned one (SAM masks + CLIP labels, needs their weights), and geometric masks + CLIP labels.
PERCEPTIONS: dict[str, dict[str, Any]] = {
    "oracle-labels": {"segmenter": "geometric", "labels": "oracle"},
    "learned": {"segmenter": "sam", "labels": "clip"},
    "clip-labels": {"segmenter": "geometric", "labels": "clip"},
    # no simulator ground truth anywhere before judging, no weights: geometric masks, colour-and-shape names
    "basic-labels": {"segmenter": "geometric", "labels": "basic"},
}
SCORERS = ("relations", "clip")

# the paper's grids, by scene family (pool-x uses the pool grid)
GRID_FOR_SCENE = {"shopping": "shopping", "pool": "pool", "pool-x": "pool", "shelf": "shelf"}


@dataclass(frozen=True)
class Variant:
    method: str
    perception: str
    scorer: str  # the scorer actually used (Physics-Only: random)

    @property
    def label(self) -> str:
        return f"{self.method} [{self.perception}, {self.scorer}]"

    @property
    def slug(self) -> str:
        return f"{self.method}-{self.perception}-{self.scorer}"


def make_variants(methods: list[str], perceptions: list[str], scorers: list[str]) -> list[Variant]:
    """The grid of variants, validated; methods with a forced scorer appear once per perception."""
    for m in methods:
        if m not in METHODS:
            raise UserError(f"unknown method {m!r}; choose one of: {', '.join(METHODS.names())}")
    for p in perceptions:
        if p not in PERCEPTIONS:
            raise UserError(f"unknown perception {p!r}; choose one of: {', '.join(PERCEPTIONS)}")
    for s in scorers:
        if s not in SCORERS:
            raise UserError(f"unknown scorer {s!r}; choose one of: {', '.join(SCORERS)}")
    out: list[Variant] = []
    for m in methods:
        cfg = METHODS.create(m)
        if cfg.check is not None:
            cfg.check()
        for p in perceptions:
            for s in ([cfg.scorer] if cfg.scorer else scorers):
                v = Variant(m, p, s)
                if v not in out:
                    out.append(v)
    return out


def perception_config(variant: Variant, **overrides: Any) -> Any:
    """The PerceptionConfig of a variant; ``overrides`` (dotted paths, e.g. ``clip.model``) apply to every choice."""
    from dream2real.perception.config import PerceptionConfig
    from dream2real.utils.config import apply

    method = METHODS.create(variant.method)
    return apply(PerceptionConfig(), {**PERCEPTIONS[variant.perception], **overrides, **method.perception})


def imagine_config(variant: Variant, scene: str, seed: int, grid: str = "paper", **overrides: Any) -> Any:
    """The ImagineConfig of a variant for a scene: the paper's grid preset, the method's overrides."""
    from dream2real.imagination.config import ImagineConfig

    method = METHODS.create(variant.method)
    preset = GRID_FOR_SCENE.get(scene, "default") if grid == "paper" else grid
    kw = {**method.imagine, **overrides, "scorer": variant.scorer, "seed": seed}
    return ImagineConfig.preset(preset, **kw)


def run_config(variant: Variant, scene: str, seed: int, grid: str = "paper",
               imagine_overrides: dict[str, Any] | None = None,
               perception_overrides: dict[str, Any] | None = None,
               execution_overrides: dict[str, Any] | None = None) -> Any:
    """The whole config tree one benchmark run uses (the rules parser; execution's defaults unless overridden)."""
    from dream2real.config import Dream2RealConfig
    from dream2real.utils.config import apply

    cfg = Dream2RealConfig(perception=perception_config(variant, **(perception_overrides or {})),
                           imagination=imagine_config(variant, scene, seed, grid, **(imagine_overrides or {})))
    return apply(cfg, {f"execution.{k}": v for k, v in (execution_overrides or {}).items()})
