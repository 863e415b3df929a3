"""The training split of an experiment, rebuilt from its campaign's config alone (no CFD data).

``bench/train_range.py`` uses it to record the training grid and signed-distance range of checkpoints
trained before training recorded them: the campaign (``conf/campaign/``) says which geometries and wind
directions its samples have (:func:`windplan.cfd.campaign.plan_samples` draws them from its seed), the
experiment (``conf/experiment/``) how they were split (:func:`windplan.data.splits.split_by_geometry`, the
same seed, held-out families and tiles).
"""

from __future__ import annotations

import math
from typing import Any

from omegaconf import OmegaConf

from windplan.cfd.campaign import plan_samples
from windplan.data.splits import heldout_geometries, split_by_geometry
from windplan.geometry.procedural import family_of
from windplan.tasks import compose
from windplan.tasks.simulate import campaign_geometries


def run(campaign_name: str, experiment: str) -> tuple[list[Any], dict[str, Any], Any]:
    """The samples of ``conf/campaign/<campaign_name>`` in the training split of ``experiment=<experiment>``
    (only those at the experiment's spacing: a campaign mixes tunnel and city scale), their scenes by
    geometry id, and the composed train config."""
    sim = compose("simulate", [f"campaign={campaign_name}", "paths.output_dir=unused"])
    train = compose("train", [f"experiment={experiment}", "paths.output_dir=unused"])
    campaign = OmegaConf.to_container(sim.campaign, resolve=True)
    geos = campaign_geometries(campaign)  # type: ignore[arg-type]
    samples = plan_samples(list(geos.builders), geos.per_geometry, campaign["seed"],  # type: ignore[index]
                           tuple(campaign["speed_range"]), fixed_direction=geos.fixed)  # type: ignore[index]
    dx = float(train.data.dx)
    scenes: dict[str, Any] = {}
    keep = []
    for s in samples:
        if s.geometry_id not in scenes:
            scenes[s.geometry_id] = geos.builders[s.geometry_id]()
        if math.isclose(scenes[s.geometry_id].dx, dx, rel_tol=1e-9):
            keep.append(s)
    ids = [s.geometry_id for s in keep]
    families = [family_of(scenes[g].source) for g in ids]
    held = heldout_geometries(ids, list(train.data.heldout_families), families_of=families,
                              patterns=list(train.data.heldout_geometries))
    split = split_by_geometry(ids, val=train.data.val, test=train.data.test, seed=train.data.seed, heldout=held)
    return [keep[i] for i in split["train"]], scenes, train
