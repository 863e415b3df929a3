"""The shipped surrogates (data/models/) load safely and serve their scenes: the tunnel model beats a no-skill
field on the shipped CFD winds and its plans leave the naive path where the wind matters; the city model serves a
Helsinki tile."""

from pathlib import Path

import numpy as np
import pytest

from windplan.cfd.shards import iter_samples
from windplan.challenge import ChallengeWeights
from windplan.challenge.spec import ChallengeSpec
from windplan.geometry import Box
from windplan.geometry.windtunnel import scenario1, scenario2
from windplan.model import load_surrogate
from windplan.planning.sources import Judge, plan_source

DATA = Path(__file__).resolve().parents[2] / "data"
SHIPPED = DATA / "models" / "surrogate_tunnel.pt"
CITY = DATA / "models" / "surrogate_city.pt"
pytestmark = pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped surrogate in data/models")


def _nl2(pred, target, fluid, channel=0):
    return float(np.linalg.norm((pred[channel] - target[channel])[fluid]) / np.linalg.norm(target[channel][fluid]))


@pytest.fixture(scope="module")
def tunnel():
    return load_surrogate(SHIPPED, dx=0.125)


def test_shipped_surrogate_is_small_self_describing_and_fits_the_tunnel_scenes(tunnel):
    assert SHIPPED.stat().st_size <= 10 * 2**20
    info = tunnel.describe()
    assert info["channels"] == ["u", "v", "w", "k"] and info["dx"] == 0.125
    scene = scenario1()
    fields = tunnel.predict(scene, speed=5.0, wind_from_deg=270.0)
    assert fields.shape == (4, *scene.shape) and np.isfinite(fields).all()
    assert (fields[:, scene.occupancy] == 0).all() and (fields[3] >= 0).all()


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_the_tunnel_surrogate_beats_the_no_skill_field_by_the_model_card_s_factor(tunnel, name):
    # The no-skill field knows the inflow but not the buildings: the CFD's inlet plane carried downstream.
    # The model card's held-out error is half the best baseline's (13.8 % vs 26.6 %); a model that is not
    # twice as good as knowing nothing here, on scenes of its own training families, has lost what it learnt.
    scene = {"scenario1": scenario1, "scenario2": scenario2}[name]()
    (cfd,) = iter_samples(DATA / "flows" / f"{name}.h5")
    fluid = ~scene.occupancy
    pred = tunnel.predict(scene, speed=float(cfd.attrs["speed"]), wind_from_deg=float(cfd.attrs["wind_from_deg"]))
    no_skill = np.broadcast_to(cfd.fields[:, :1], cfd.fields.shape) * fluid
    assert _nl2(pred, cfd.fields, fluid) < 0.5 * _nl2(no_skill, cfd.fields, fluid)


def test_a_surrogate_plan_leaves_the_naive_path_where_the_wind_matters(tunnel):
    # Scenario 1's mission passes the tower's wake: the surrogate's wind must steer the path off the naive one,
    # to a path that is cheaper on the CFD challenge (the paper's result), not merely another path.
    scene = scenario1()
    (cfd,) = iter_samples(DATA / "flows" / "scenario1.h5")
    spec = ChallengeSpec("paper", ChallengeWeights(sigma_m=0.15))
    planner = {"clearance_m": 0.1, "v_max": 0.5, "a_max": 1.0, "poly4d_error_m": None}
    corridor = Box((0.5, 0.5, 0.3), (3.5, 2.5, 2.6))
    judge = Judge(*spec.field(cfd.fields, scene, 0.5), scene, 0.1)
    flows = {"surrogate": tunnel.predict(scene, speed=5.0, wind_from_deg=270.0), "naive": None}
    plans = {s: plan_source(spec.source_cost(s, f, scene, 0.5), scene, (0.7, 2.0, 0.8), (3.3, 1.0, 0.8),
                            corridor=corridor, planner=planner, judge=judge) for s, f in flows.items()}
    surrogate, naive = plans["surrogate"], plans["naive"]
    assert surrogate.plan.cells.shape != naive.plan.cells.shape or (surrogate.plan.cells != naive.plan.cells).any()
    assert surrogate.row["regret"] < naive.row["regret"]


@pytest.mark.skipif(not CITY.exists(), reason="no shipped city surrogate in data/models")
def test_the_shipped_city_surrogate_loads_and_serves_a_helsinki_tile():
    from windplan.geometry.tiles import load_tile

    city = load_surrogate(CITY, dx=4.0)
    assert CITY.stat().st_size <= 10 * 2**20 and city.describe()["channels"] == ["u", "v", "w", "k"]
    tile = load_tile(DATA / "osm" / "helsinki_centre.osm.pbf", footprint=200.0, dx=4.0, shape=(64, 64, 16), clip=True)
    assert tile.occupancy.any()
    fields = city.predict(tile, speed=5.0, wind_from_deg=270.0)
    assert fields.shape == (4, *tile.shape) and np.isfinite(fields).all() and (fields[:, tile.occupancy] == 0).all()
    top = ~tile.occupancy[:, :, -4:]
    # wind from the west blows east (+x) above the roofs, at the order of the incident speed
    assert 0.3 * 5.0 < fields[0, :, :, -4:][top].mean() < 2.0 * 5.0 and (fields[3] >= 0).all()
