"""Smoothing and coarse-to-fine search on synthetic score fields."""

from __future__ import annotations

import numpy as np

from dream2real.imagination.search import search, smooth


def test_smoothing_excludes_invalid_cells():
    s = np.zeros((5, 5, 1, 1), np.float32)
    s[2, 2] = 1.0
    s[2, 3] = 100.0  # invalid: must not leak
    mask = np.ones_like(s, bool)
    mask[2, 3] = False
    out = smooth(s, mask)
    assert np.isnan(out[2, 3, 0, 0])
    assert out[2, 2, 0, 0] < 1.0 and out[2, 1, 0, 0] > 0
    assert np.nanmax(out) < 1.0


def _field(shape, centre, seed):
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    f = np.exp(-((i - centre[0]) ** 2 + (j - centre[1]) ** 2) / (2 * 6.0 ** 2))
    f = f[..., None, None] * np.array([1.0, 0.8, 0.6])[None, None, :, None]
    return (f + 0.01 * rng.random(f.shape)).astype(np.float32)


def test_coarse_to_fine_matches_dense_with_few_scores():
    shape = (100, 100, 3, 1)
    hits = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        centre = rng.uniform(10, 90, 2)
        f = _field(shape, centre, seed)
        valid = rng.random(shape) > 0.2

        def fn(flat, f=f):
            return f.reshape(-1)[flat]

        dense = search(valid, fn, coarse_to_fine=False)
        c2f = search(valid, fn, coarse_to_fine=True)
        assert c2f.n_scored <= 0.05 * valid.size
        hits += dense.best == c2f.best
    assert hits >= 5


def test_no_smooth_picks_raw_argmax():
    shape = (20, 20, 1, 1)
    f = np.random.default_rng(0).random(shape).astype(np.float32)
    valid = np.ones(shape, bool)
    r = search(valid, lambda flat: f.reshape(-1)[flat], coarse_to_fine=False, smoothing=False)
    assert r.best == int(np.argmax(f))


def test_goal_candidates_best_first_and_distinct():
    shape = (30, 30, 2, 1)
    f = _field(shape, (12, 17), 3)
    valid = np.random.default_rng(1).random(shape) > 0.1
    r = search(valid, lambda flat: f.reshape(-1)[flat], coarse_to_fine=False, candidates=16)
    assert r.candidates[0] == r.best
    assert len(r.candidates) == 16 and len(set(r.candidates)) == 16
    assert valid.reshape(-1)[r.candidates].all()
    sm = r.smoothed.reshape(-1)[r.candidates[1:]]
    assert np.all(np.diff(sm) <= 1e-6)  # after the chosen goal, best smoothed score first
    assert search(valid, lambda flat: f.reshape(-1)[flat], coarse_to_fine=False).candidates == []


def _turned_field(shape, centre, best_o, seed):
    """A smooth peak in x-y whose height depends on the orientation: the best turn (``best_o``) scores highest,
    and each orientation rests at its own height (one valid height per orientation and column)."""
    rng = np.random.default_rng(seed)
    X, Y, Z, O = shape
    i, j = np.meshgrid(np.arange(X), np.arange(Y), indexing="ij")
    peak = np.exp(-((i - centre[0]) ** 2 + (j - centre[1]) ** 2) / (2 * 5.0 ** 2))
    turn = 0.4 + 0.6 * np.exp(-0.5 * (np.minimum(np.abs(np.arange(O) - best_o), O - np.abs(np.arange(O) - best_o))
                                      / 0.5) ** 2)
    f = peak[..., None, None] * turn[None, None, None, :] + 0.01 * rng.random(shape)
    valid = np.zeros(shape, bool)
    z_of_o = rng.integers(0, Z, O)  # the height each orientation rests at
    valid[:, :, z_of_o, np.arange(O)] = True
    valid &= rng.random(shape) > 0.15
    return f.astype(np.float32), valid


def test_budgeted_search_stays_within_budget_and_finds_the_dense_argmax():
    """The image scorers' search: orientations together at the coarse level, then every orientation at the best
    positions; the best turn is rarely the first valid one, and rests at its own height."""
    shape = (80, 80, 6, 12)
    hits = 0
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        f, valid = _turned_field(shape, rng.uniform(10, 70, 2), int(rng.integers(0, 12)), seed)

        def fn(flat, f=f):
            return f.reshape(-1)[flat]

        dense = search(valid, fn, coarse_to_fine=False)
        bud = search(valid, fn, budget=600)
        assert bud.n_scored <= 600 and bud.n_scored < 0.02 * valid.sum()
        assert valid.reshape(-1)[bud.best]
        hits += dense.best == bud.best
    assert hits == 12  # without the orientation sweeps: 10 of 12


def test_budget_larger_than_the_valid_poses_scores_them_all():
    shape = (10, 10, 2, 4)
    f, valid = _turned_field(shape, (5, 5), 1, 0)
    r = search(valid, lambda flat: f.reshape(-1)[flat], budget=1000)
    assert r.n_scored == int(valid.sum())
