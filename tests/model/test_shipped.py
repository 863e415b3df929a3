"""The shipped surrogate (data/models/surrogate_tunnel.pt) loads safely and serves the tunnel scenes."""

from pathlib import Path

import numpy as np
import pytest

from windplan.cfd.shards import iter_samples
from windplan.geometry.windtunnel import scenario1
from windplan.model import load_surrogate

DATA = Path(__file__).resolve().parents[2] / "data"
SHIPPED = DATA / "models" / "surrogate_tunnel.pt"
pytestmark = pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped surrogate in data/models")


def test_shipped_surrogate_is_small_self_describing_and_fits_the_tunnel_scenes():
    assert SHIPPED.stat().st_size <= 10 * 2**20
    surrogate = load_surrogate(SHIPPED, dx=0.125)
    info = surrogate.describe()
    assert info["channels"] == ["u", "v", "w", "k"] and info["dx"] == 0.125
    scene = scenario1()
    fields = surrogate.predict(scene, speed=5.0, wind_from_deg=270.0)
    assert fields.shape == (4, *scene.shape) and np.isfinite(fields).all()
    assert (fields[:, scene.occupancy] == 0).all() and (fields[3] >= 0).all()
    # Against the shipped CFD wind of the same scene: the right flow, not just the right shape.
    (cfd,) = iter_samples(DATA / "flows" / "scenario1.h5")
    fluid = ~scene.occupancy
    nl2_u = np.linalg.norm((fields[0] - cfd.fields[0])[fluid]) / np.linalg.norm(cfd.fields[0][fluid])
    assert nl2_u < 0.3
