"""Tiny real shards for the data tests, written with the project's own writer."""

from __future__ import annotations

from pathlib import Path

import pytest

from windplan.data.synthetic import write_synthetic_dataset


@pytest.fixture(scope="session")
def shard_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 geometries x 2 speeds at 16 x 16 x 8 (dx 4 m), winds from 270 and 180, 2 samples per shard."""
    out = tmp_path_factory.mktemp("shards")
    write_synthetic_dataset(out, n_geometries=6, speeds=(2.0, 5.0), grid=(16, 16, 8), wind_from_deg=(270.0, 180.0))
    return out
