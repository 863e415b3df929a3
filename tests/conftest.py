"""Shared fixtures: tiny real inputs built with the project's own code."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WINDPLAN_ROOT", str(REPO_ROOT))


@pytest.fixture()
def two_box_occupancy() -> np.ndarray:
    """A 24 x 16 x 10 grid with two box buildings of 4 and 7 cells height."""
    occ = np.zeros((24, 16, 10), dtype=bool)
    occ[5:9, 4:8, :4] = True
    occ[14:18, 9:13, :7] = True
    return occ
