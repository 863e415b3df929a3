"""Study fixtures: scenario 1 (its shipped CFD wind) as the task layer composes it."""

from __future__ import annotations

import pytest
from study_helpers import DATA


@pytest.fixture(scope="session")
def scenario1_config():
    from windplan.tasks.study import scene_config

    return scene_config("scenario1", DATA)
