"""Inference over grids larger than the training grid: sliding windows, blending, inputs kept in range."""

import numpy as np
import pytest

from windplan.geometry import Scene
from windplan.model import SurrogateError, load_surrogate
from windplan.model.inference import sliding_windows, window_starts, window_weights


def test_blending_returns_what_every_window_agrees_on():
    x = np.random.default_rng(0).normal(size=(40, 24, 8)).astype(np.float32)
    calls = []

    def exact(batch):  # every window predicts the truth: the blend must be the truth, wherever windows overlap
        calls.append(len(batch))
        return np.stack([np.stack([b, 2 * b]) for b in batch])

    for blend in ("gaussian", "triangle"):
        out = sliding_windows(x, (16, 16, 8), exact, overlap=0.5, blend=blend)
        np.testing.assert_allclose(out, np.stack([x, 2 * x]), rtol=1e-5, atol=1e-5)
    assert window_starts(40, 16, 0.5) == [0, 8, 16, 24] and window_starts(24, 16, 0.5) == [0, 8]
    assert window_starts(10, 16, 0.5) == [0] and window_starts(40, 16, 0.0) == [0, 16, 24]
    w = window_weights((16, 16, 8), "gaussian")
    assert w.shape == (16, 16, 8) and w.min() >= 1e-3 and w.max() == 1.0 and np.allclose(w, w[::-1, ::-1])
    with pytest.raises(SurrogateError, match=r"window \[48, 16, 8\] exceeds the grid \[40, 24, 8\]"):
        sliding_windows(x, (48, 16, 8), exact)


def test_a_window_larger_than_the_grid_is_one_pass_over_it(trained_checkpoint):
    surrogate = load_surrogate(trained_checkpoint)
    assert surrogate.window == (16, 16, 8)  # the training grid, from the checkpoint
    sdf = np.random.default_rng(1).uniform(-2, 30, (12, 12, 6)).astype(np.float32)
    whole = surrogate.with_inference(window=None).predict_model_frame(sdf, 4.0)
    np.testing.assert_array_equal(surrogate.with_inference(window=(64, 64, 32)).predict_model_frame(sdf, 4.0), whole)
    np.testing.assert_array_equal(surrogate.predict_model_frame(sdf, 4.0), whole)
    for bad, match in [({"window": (16, 15, 8)}, "multiples of 4"), ({"overlap": 1.0}, "window overlap must be < 1, got 1.0"),
                       ({"blend": "median"}, "unknown window blend")]:
        with pytest.raises(SurrogateError, match=match):
            surrogate.with_inference(**bad)


def test_large_grids_go_window_by_window(trained_checkpoint):
    surrogate = load_surrogate(trained_checkpoint)
    occ = np.zeros((40, 32, 8), dtype=bool)
    occ[10:14, 8:12, :4] = True
    occ[26:30, 20:24, :6] = True
    scene = Scene(occ, dx=4.0)
    windows = surrogate.predict(scene, 4.0, 270.0)
    whole = surrogate.with_inference(window=None).predict(scene, 4.0, 270.0)
    assert windows.shape == whole.shape == (4, 40, 32, 8) and np.isfinite(windows).all()
    assert (windows[:, occ] == 0).all() and (windows[3] >= 0).all()
    assert not np.allclose(windows, whole)  # the network saw training-size inputs, not the whole grid at once
    # Each window is the network on that crop alone: where one window alone covers a cell, the value is its own.
    sdf = surrogate.clip_inputs(scene.sdf())
    corner = surrogate.with_inference(window=None).predict_model_frame(sdf[:16, :16], 4.0)
    np.testing.assert_allclose(surrogate.predict_model_frame(scene.sdf(), 4.0)[:, 0, 0], corner[:, 0, 0], rtol=1e-4,
                               atol=1e-6)


def test_a_tile_without_buildings_is_open_terrain_in_the_training_range(trained_checkpoint):
    surrogate = load_surrogate(trained_checkpoint)
    empty = Scene(np.zeros((48, 32, 8), dtype=bool), dx=4.0)
    calls = []
    net = surrogate._network

    def counting(batch, speed):
        calls.append(len(batch))
        return net(batch, speed)

    surrogate._network = counting
    out = surrogate.predict(empty, 5.0, 270.0)
    assert np.isfinite(out).all() and (out[3] >= 0).all() and out[0].mean() > 0
    # Its signed distance (the domain diagonal, "far") is clipped to the largest training distance per level, so
    # every window sees the same input and the network runs once.
    assert sum(calls) == 1
    top = np.asarray(surrogate.stats.sdf_max, dtype=np.float32)
    at_range = np.broadcast_to(top[None, None, :8], empty.shape).copy()
    np.testing.assert_allclose(surrogate.predict_model_frame(at_range, 5.0),
                               surrogate.predict_model_frame(empty.sdf(), 5.0), rtol=1e-6, atol=1e-7)
    assert empty.sdf().max() > top.max()
    assert not surrogate.predict(empty, 0.0, 270.0).any()
