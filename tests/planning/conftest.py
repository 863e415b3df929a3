import numpy as np
import pytest


def random_field(shape, seed, blocked=0.2):
    """Random costs in [0.5, 3] with random impassable (+inf) cells; corners kept free."""
    rng = np.random.default_rng(seed)
    cost = rng.uniform(0.5, 3.0, shape)
    cost[rng.random(shape) < blocked] = np.inf
    cost[0, 0, 0] = cost[-1, -1, -1] = cost[0, -1, 0] = 1.0
    return cost


@pytest.fixture
def make_field():
    """The :func:`random_field` builder, as a fixture (test modules need not import conftest)."""
    return random_field


@pytest.fixture
def tower_scene():
    """20 x 16 x 10 cells at 0.5 m: one tower in the middle, free corners."""
    occ = np.zeros((20, 16, 10), bool)
    occ[8:12, 4:12, :8] = True
    return occ, 0.5, np.array([-2.0, 1.0, 0.0])
