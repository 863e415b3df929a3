"""Campaigns with the real lbmpy engine on a tiny grid: planning, resume, rejection, interruption."""

import json

import numpy as np
import pytest

from windplan.cfd.campaign import REJECTED_LOG, finished_ids, plan_samples, run_campaign
from windplan.cfd.errors import CfdError
from windplan.cfd.schedule import Schedule
from windplan.cfd.shards import iter_samples, list_shards
from windplan.geometry import Scene

pytest.importorskip("lbmpy")

GRID = (32, 16, 16)
SCHEDULE = Schedule(120, 60, 10, check_every=40, name="campaign-test")


def _scene(geometry_id: str) -> Scene:
    occ = np.zeros(GRID, dtype=bool)
    shift = int(geometry_id[-1])
    occ[8 + shift:12 + shift, 6:10, :4 + shift] = True
    return Scene(occ, 4.0, name=geometry_id, source={"kind": "test", "id": geometry_id})


@pytest.fixture(scope="module")
def solver():
    from windplan.cfd import make_solver

    return make_solver("lbmpy", buffer_cells=4)


def test_plans_are_deterministic_and_stable_under_growth():
    a = plan_samples(["g0", "g1"], 3, seed=7, fixed_direction={"g1": 270.0})
    assert a == plan_samples(["g0", "g1"], 3, seed=7, fixed_direction={"g1": 270.0})
    grown = plan_samples(["g0", "g1", "g2"], 5, seed=7, fixed_direction={"g1": 270.0})
    assert set(a) <= set(grown)  # adding geometries or samples keeps the planned ones
    assert len({s.sample_id for s in grown}) == 15
    assert all(0.0 <= s.speed <= 6.5 for s in grown) and {s.wind_from_deg for s in grown if s.geometry_id == "g1"} == {270.0}
    assert a != plan_samples(["g0", "g1"], 3, seed=8)
    with pytest.raises(CfdError, match="geometry id"):
        plan_samples(["bad/id"], 1, seed=0)
    with pytest.raises(CfdError, match="speed_range"):
        plan_samples(["g0"], 1, seed=0, speed_range=(-1.0, 2.0))


def test_campaign_resumes_without_duplicates(tmp_path, solver):
    plan = plan_samples(["g0", "g1"], 3, seed=3)
    first = run_campaign(plan[:4], _scene, solver, SCHEDULE, tmp_path, shard_size=3, progress=False)
    assert first.accepted == 4 and len(first.shards) == 2
    again = run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, shard_size=3, progress=False)
    assert again.already_done == 4 and again.accepted == 2
    ids = [s.sample_id for shard in list_shards(tmp_path) for s in iter_samples(shard)]
    assert sorted(ids) == sorted(s.sample_id for s in plan)  # every sample once, none twice
    (sample,) = [s for s in iter_samples(list_shards(tmp_path)[0]) if s.sample_id == plan[0].sample_id]
    assert sample.attrs["speed"] == plan[0].speed and sample.attrs["engine"] == "lbmpy"
    assert sample.attrs["geometry_id"] == "g0" and np.isfinite(sample.fields).all()
    assert (sample.sdf[sample.occupancy] < 0).all()
    assert run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, progress=False).accepted == 0


def test_parts_split_the_plan(tmp_path, solver):
    plan = plan_samples(["g0"], 4, seed=5)
    for part in (0, 1):
        run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, shard_size=8, part=part, parts=2, progress=False)
    done, _ = finished_ids(tmp_path)
    assert done == {s.sample_id for s in plan} and len(list_shards(tmp_path)) == 2
    with pytest.raises(CfdError, match="part"):
        run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, part=2, parts=2)


def test_unstable_runs_are_logged_and_never_sharded(tmp_path, solver):
    from windplan.cfd import make_solver

    touchy = make_solver("lbmpy", buffer_cells=4, max_lattice_velocity=1e-3)  # every moving run "explodes"
    plan = plan_samples(["g0"], 2, seed=1, speed_range=(2.0, 3.0))
    summary = run_campaign(plan, _scene, touchy, SCHEDULE, tmp_path, progress=False)
    assert summary.rejected == 2 and summary.accepted == 0 and list_shards(tmp_path) == []
    lines = [json.loads(line) for line in (tmp_path / REJECTED_LOG).read_text().splitlines()]
    assert {line["sample_id"] for line in lines} == {s.sample_id for s in plan}
    assert all("velocity" in line["reason"] for line in lines)
    # A rejected sample is not retried on resume.
    assert run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, progress=False).already_rejected == 2


def test_an_interrupted_campaign_keeps_finished_samples(tmp_path, solver):
    plan = plan_samples(["g0", "g1"], 2, seed=9)
    calls = {"n": 0}

    def scene_then_interrupt(gid: str) -> Scene:
        calls["n"] += 1
        if calls["n"] == 2:  # Ctrl-C while moving on to the second geometry
            raise KeyboardInterrupt
        return _scene(gid)

    with pytest.raises(KeyboardInterrupt):
        run_campaign(plan, scene_then_interrupt, solver, SCHEDULE, tmp_path, shard_size=10, progress=False)
    done, _ = finished_ids(tmp_path)
    assert done == {plan[0].sample_id, plan[1].sample_id}  # flushed before stopping
    resumed = run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, shard_size=10, progress=False)
    assert resumed.already_done == 2 and resumed.accepted == 2


def test_an_engine_failure_stops_the_campaign_and_is_retried_on_resume(tmp_path, solver, monkeypatch):
    from windplan.cfd.errors import EngineFailure
    from windplan.cfd.lbmpy_engine import LbmpySimulation

    plan = plan_samples(["g0", "g1"], 2, seed=4)
    real_run = LbmpySimulation.run
    simulations: list[LbmpySimulation] = []  # kept alive, so that no two share an identity

    def run_then_fail(self, steps, sample=False):  # the engine dies (say, out of memory) in the third sample
        if not any(s is self for s in simulations):
            simulations.append(self)
        if len(simulations) == 3 and self.step > 0:
            raise MemoryError("cannot allocate the populations")
        return real_run(self, steps, sample)

    monkeypatch.setattr(LbmpySimulation, "run", run_then_fail)
    with pytest.raises(EngineFailure, match="MemoryError: cannot allocate"):
        run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, shard_size=10, progress=False)
    done, rejected = finished_ids(tmp_path)
    assert done == {plan[0].sample_id, plan[1].sample_id}  # the finished ones were flushed
    assert rejected == set() and not (tmp_path / REJECTED_LOG).exists()  # an engine failure is no rejection
    monkeypatch.setattr(LbmpySimulation, "run", real_run)
    resumed = run_campaign(plan, _scene, solver, SCHEDULE, tmp_path, shard_size=10, progress=False)
    assert resumed.already_done == 2 and resumed.accepted == 2 and resumed.rejected == 0


def test_a_single_run_reports_progress_and_fails_loudly(solver, monkeypatch):
    from windplan.cfd.errors import EngineFailure
    from windplan.cfd.inflow import Inflow
    from windplan.cfd.lbmpy_engine import LbmpySimulation

    seen = []
    result = solver.solve(_scene("g0"), Inflow(3.0), SCHEDULE, progress=lambda step, total: seen.append((step, total)))
    assert result.stable and seen[-1] == (SCHEDULE.total_steps, SCHEDULE.total_steps)
    assert [s for s, _ in seen] == sorted({s for s, _ in seen})  # one call per stretch, in order

    def broken(self, steps, sample=False):
        raise RuntimeError("kernel crashed")

    monkeypatch.setattr(LbmpySimulation, "run", broken)
    with pytest.raises(EngineFailure, match="failed at step 0 of 120: RuntimeError: kernel crashed"):
        solver.solve(_scene("g0"), Inflow(3.0), SCHEDULE)


TERMINABLE = """
import sys
import numpy as np
from windplan.cfd.campaign import plan_samples, run_campaign
from windplan.cfd.schedule import Schedule
from windplan.cfd import make_solver
from windplan.geometry import Scene

def scene(gid):
    print("scene", gid, flush=True)
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[8:12, 6:10, :4] = True
    return Scene(occ, 4.0, name=gid)

plan = plan_samples(["g0", "g1", "g2"], 2, seed=2)
run_campaign(plan, scene, make_solver("lbmpy", buffer_cells=4, threads=1), Schedule(400, 200, 10, check_every=200),
             sys.argv[1], shard_size=100, progress=False)
"""


def test_sigterm_flushes_the_finished_samples(tmp_path):
    import signal
    import subprocess
    import sys

    script = tmp_path / "terminable.py"
    script.write_text(TERMINABLE)
    out = tmp_path / "campaign"
    proc = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:  # the second geometry starts: both samples of the first are finished, none flushed
        if line.strip() == "scene g1":
            break
    assert not out.exists() or list_shards(out) == []
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) != 0
    done, _ = finished_ids(out)
    assert {"g0-000", "g0-001"} <= done and len(done) <= 3


KILLABLE = """
import sys
import numpy as np
from windplan.cfd.campaign import plan_samples, run_campaign
from windplan.cfd.schedule import Schedule
from windplan.cfd import make_solver
from windplan.geometry import Scene

def scene(gid):
    occ = np.zeros((32, 16, 16), dtype=bool)
    occ[8:12, 6:10, :4] = True
    return Scene(occ, 4.0, name=gid)

plan = plan_samples(["g0"], 6, seed=2)
run_campaign(plan, scene, make_solver("lbmpy", buffer_cells=4), Schedule(2000, 1000, 10, check_every=500),
             sys.argv[1], shard_size=1, progress=False)
"""


@pytest.mark.slow
def test_a_killed_campaign_resumes_without_duplicates(tmp_path, solver):
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "killable.py"
    script.write_text(KILLABLE)
    out = tmp_path / "campaign"
    proc = subprocess.Popen([sys.executable, str(script), str(out)])
    deadline = time.time() + 300
    while time.time() < deadline and not (out.exists() and list_shards(out)):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before, _ = finished_ids(out)
    assert 1 <= len(done_before) < 6
    plan = plan_samples(["g0"], 6, seed=2)
    summary = run_campaign(plan, _scene, solver,
                           Schedule(2000, 1000, 10, check_every=500), out, shard_size=1, progress=False)
    ids = [s.sample_id for shard in list_shards(out) for s in iter_samples(shard)]
    assert summary.already_done == len(done_before) and sorted(ids) == sorted(s.sample_id for s in plan)
