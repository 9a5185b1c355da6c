"""imagine() end to end, the run folder, bad input and the CLI command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dream2real.errors import UserError
from dream2real.imagination import ImagineConfig, NoValidPoseError, imagine, write_run
from dream2real.utils.io import OutputExistsError
from tests.imagination.conftest import make_task

CFG = ImagineConfig(grid=(41, 41, 3), scorer="relations")


def test_deterministic_and_complete(scene):
    a = imagine(scene, make_task(), CFG, show_progress=False)
    b = imagine(scene, make_task(), CFG, show_progress=False)
    assert np.array_equal(a.goal_transform, b.goal_transform)
    assert a.scorer == "relations"
    T = a.goal_transform
    assert np.allclose(T[:3, 3], a.goal_position) and a.goal_quaternion.shape == (4,)
    # the motion moves the scanned centroid onto the goal position
    c = scene.object(1).centroid
    assert np.allclose(a.goal_motion[:3, :3] @ c + a.goal_motion[:3, 3], a.goal_position, atol=1e-6)
    assert a.valid[a.best_index]
    assert {"sampled", "valid", "scored"} <= set(a.counts) and a.counts["scored"] <= a.counts["valid"]
    assert {"validity", "score", "search"} <= set(a.timings)
    assert a.images["best"].shape[2] == 3 and len(a.images["topk"]) == len(a.top)


def test_a_scorer_that_renders_nothing_sets_up_no_renderer_until_the_figures(scene, monkeypatch):
    """The goal costs only what the chosen scorer uses: the relations scorer renders nothing, so the renderer is
    set up only when the figures are asked for (write_run), and their time is not in the goal's total."""
    import dream2real.imagination.render as render

    made = []
    real = render.PointRenderer.__init__

    def counting(self, *a, **k):
        made.append(1)
        real(self, *a, **k)

    monkeypatch.setattr(render.PointRenderer, "__init__", counting)
    r = imagine(scene, make_task(), CFG, show_progress=False)
    assert made == [] and "render_setup" not in r.timings and "figures" not in r.timings
    total = r.timings["total"]
    assert r.images["best"].shape[2] == 3 and made == [1]
    assert r.timings["figures"] > 0 and r.timings["total"] == total
    r.images  # noqa: B018 - rendered once
    assert made == [1]


def test_figures_written_later_are_the_same_files(scene, tmp_path):
    from dream2real.imagination.output import FIGURES, write_figures

    r = imagine(scene, make_task(), CFG, show_progress=False)
    write_run(r, tmp_path / "now")
    write_run(r, tmp_path / "later", figures=False)
    assert not any((tmp_path / "later" / n).exists() for n in FIGURES)
    write_figures(r, tmp_path / "later")
    for n in FIGURES:
        assert (tmp_path / "now" / n).read_bytes() == (tmp_path / "later" / n).read_bytes()


def test_random_scorer_is_seeded(scene):
    cfg = CFG.replace(scorer="random", seed=5)
    a = imagine(scene, make_task(), cfg, show_progress=False)
    b = imagine(scene, make_task(), cfg, show_progress=False)
    c = imagine(scene, make_task(), cfg.replace(seed=6), show_progress=False)
    assert a.best_index == b.best_index and a.valid[a.best_index] and c.valid[c.best_index]


def test_ablation_switches_run(scene):
    cfg = CFG.replace(**{"search.smoothing": False, "search.coarse_to_fine": False, "render.show_distractors": True,
                         "render.visual_model": "one_view"})
    r = imagine(scene, make_task(), cfg, show_progress=False)
    # dense: every valid pose not hovering over a valid one below it (see lowest_of_stacks)
    assert r.counts["scored"] == r.counts["resting"] and 0 < r.counts["resting"] <= r.counts["valid"]


def test_write_run(scene, tmp_path):
    r = imagine(scene, make_task(), CFG, show_progress=False)
    out = write_run(r, tmp_path / "run")
    names = sorted(p.name for p in out.iterdir())
    # the run's files, and the marker that lets a later --overwrite replace this folder (dream2real's own)
    assert names == [".dream2real-output", "best.png", "heatmap.png", "report.html", "result.json", "scores.npz",
                     "topk.png"]
    d = json.loads((out / "result.json").read_text())
    assert len(d["goal"]["position"]) == 3 and len(d["goal"]["quaternion"]) == 4
    assert np.array(d["goal"]["transform"]).shape == (4, 4)
    assert d["movable"] == {"id": 1, "name": "ball"} and d["scorer"] == "relations"
    assert "heatmap.png" in (out / "report.html").read_text()
    with pytest.raises(OutputExistsError):
        write_run(r, tmp_path / "run")
    write_run(r, tmp_path / "run", overwrite=True)


def test_no_valid_pose_says_why(scene):
    # a workspace inside the block: every pose collides
    cfg = CFG.replace(workspace=(0.03, -0.07, 0.17, 0.07, 0.003, 0.04), grid=(5, 5, 2))
    with pytest.raises(NoValidPoseError, match="collide"):
        imagine(scene, make_task(), cfg, show_progress=False)
    # every height far above anything: unsupported
    cfg = CFG.replace(workspace=(-0.2, -0.2, 0.2, 0.2, 0.3, 0.4), grid=(5, 5, 2))
    with pytest.raises(NoValidPoseError, match="nothing within the support gap"):
        imagine(scene, make_task(), cfg, show_progress=False)


def test_bad_task_ids(scene):
    t = make_task()
    t.movable = 99
    with pytest.raises(UserError, match="99"):
        imagine(scene, t, CFG, show_progress=False)


# ------------------------------------------------------------------------ CLI
@pytest.fixture
def fake_perception(monkeypatch, scene):
    import dream2real.perception as perception

    calls = {}

    def load_or_build(scan_root, cfg=None, rebuild=False):
        calls["scan"], calls["cfg"] = scan_root, cfg
        return scene

    monkeypatch.setattr(perception, "load_or_build", load_or_build, raising=False)
    return calls


def _scan(tmp_path):
    """The scan's folder (its model comes from fake_perception); outputs go beside it, never inside."""
    (tmp_path / "scan").mkdir(exist_ok=True)
    return tmp_path / "scan"


def test_cli_imagine(tmp_path, fake_perception, capsys):
    from dream2real.cli import main

    out = tmp_path / "run"
    rc = main(["imagine", str(_scan(tmp_path)), "put the ball next to the block", "--out", str(out), "--scorer",
               "relations", "--grid", "31x31x3", "--segmenter", "sam"])
    assert rc == 0, capsys.readouterr().err
    d = json.loads((out / "result.json").read_text())
    assert d["movable"]["name"] == "ball" and d["scorer"] == "relations"
    assert "parse" in d["timings"] and fake_perception["cfg"].segmenter == "sam"
    assert (out / "report.html").is_file()


def test_cli_missing_weights_writes_nothing(tmp_path, fake_perception, capsys):
    from dream2real.cli import main

    out = tmp_path / "run"
    rc = main(["imagine", str(_scan(tmp_path)), "put the ball next to the block", "--out", str(out), "--scorer", "clip",
               "--clip-model", str(tmp_path / "no-such-model"), "--grid", "11x11x1"])
    err = capsys.readouterr().err
    assert rc == 2 and "no-such-model" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".run*"))


def test_cli_bad_grid(tmp_path, fake_perception, capsys):
    from dream2real.cli import main

    rc = main(["imagine", str(_scan(tmp_path)), "put the ball next to the block", "--out", str(tmp_path / "r"),
               "--grid", "huge"])
    assert rc == 2 and "--grid" in capsys.readouterr().err


def test_lowest_of_stacks_keeps_one_pose_per_run_of_valid_heights():
    from dream2real.imagination.pipeline import lowest_of_stacks

    v = np.zeros((1, 2, 6, 1), bool)
    v[0, 0, [1, 2, 3, 5], 0] = True  # resting at height 1 (2 and 3 hover above it), and on something at 5
    v[0, 1, [0], 0] = True
    out = lowest_of_stacks(v)
    assert np.flatnonzero(out[0, 0, :, 0]).tolist() == [1, 5] and np.flatnonzero(out[0, 1, :, 0]).tolist() == [0]
