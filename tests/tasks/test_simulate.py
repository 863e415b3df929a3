import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from windplan.cfd.errors import CfdError, EngineUnavailableError
from windplan.cfd.shards import iter_samples, list_shards
from windplan.tasks.simulate import run

pytest.importorskip("lbmpy")
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="simulate", overrides=overrides)


def test_one_sample_writes_a_shard_a_figure_and_diagnostics(tmp_path):
    cfg = _compose(["scenario=scenario1", "scenario.dx=0.25", "schedule.preset=test", "speed=4.0",
                    "cfd.engine.options.threads=1", f"paths.output_dir={tmp_path}"])
    diag = run(cfg)
    assert diag["verdict"] == "stable" and diag["steps"] == 400
    (sample,) = iter_samples(tmp_path / "flow.h5")
    assert sample.attrs["speed"] == 4.0 and sample.attrs["engine"] == "lbmpy" and sample.fields.shape == (4, 20, 12, 12)
    assert sample.fields[0].max() > 3.0  # the wind blows
    assert (tmp_path / "flow.png").stat().st_size > 10_000 and (tmp_path / "diagnostics.json").exists()


def test_an_unstable_run_writes_no_shard(tmp_path):
    cfg = _compose(["scenario=scenario1", "scenario.dx=0.25", "schedule.preset=test",
                    "cfd.engine.options.threads=1", "+cfd.engine.options.max_lattice_velocity=0.001",
                    f"paths.output_dir={tmp_path}"])
    with pytest.raises(CfdError, match="unstable"):
        run(cfg)
    assert not (tmp_path / "flow.h5").exists() and (tmp_path / "diagnostics.json").exists()


def test_a_tiny_campaign_runs_and_resumes(tmp_path):
    def overrides(run_dir):  # every Hydra run has its own run dir; the campaign's directory stays the same
        return ["campaign=tiny", "schedule.preset=test", "cfd.engine.options.threads=1", "progress=false",
                f"paths.output_dir={run_dir}", f"paths.dataset_dir={tmp_path / 'datasets'}"]

    first = run(_compose(overrides(tmp_path / "run1")))
    assert first["accepted"] == 6 and first["rejected"] == 0
    again = run(_compose(overrides(tmp_path / "run2")))  # a plain rerun resumes
    assert again["accepted"] == 0 and again["already_done"] == 6
    samples = [s for shard in list_shards(tmp_path / "datasets" / "tiny") for s in iter_samples(shard)]
    assert len(samples) == 6 and {s.attrs["wind_from_deg"] for s in samples} == {270.0}
    assert {s.attrs["geometry_id"] for s in samples} == {"scenario1-v0", "scenario1-v1", "towers-tunnel-s0"}
    (towers,) = {json.loads(s.attrs["geometry_source"])["family"] for s in samples
                 if s.attrs["geometry_id"].startswith("towers")}
    assert towers == "towers" and all(s.fields[0].max() > 0.5 for s in samples)


def test_engine_selection_errors(tmp_path):
    with pytest.raises(CfdError, match="unknown CFD engine"):
        run(_compose(["cfd/engine=lbmpy", "cfd.engine.name=openfoam", f"paths.output_dir={tmp_path}"]))
    try:
        import xlb  # noqa: F401
    except ImportError:
        with pytest.raises(EngineUnavailableError, match=r"pip install -e \"\.\[xlb\]\""):
            run(_compose(["cfd/engine=xlb", f"paths.output_dir={tmp_path}"]))


def test_campaign_scales_out_with_the_submitit_local_launcher(tmp_path):
    """Two campaign parts as parallel local jobs of Hydra's submitit launcher, sharing one dataset directory."""
    import subprocess
    import sys

    root = CONF_DIR.parent
    out = tmp_path / "dataset"
    cmd = [sys.executable, str(root / "simulate.py"), "-m", "hydra/launcher=submitit_local", "campaign=tiny",
           "campaign.parts=2", "campaign.part=0,1", f"campaign.out_dir={out}", "schedule.preset=test",
           "cfd.engine.options.threads=1", "progress=false", f"hydra.sweep.dir={tmp_path / 'multirun'}",
           "hydra.launcher.timeout_min=10"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    samples = [s.sample_id for shard in list_shards(out) for s in iter_samples(shard)]
    assert sorted(samples) == ["scenario1-v0-000", "scenario1-v0-001", "scenario1-v1-000", "scenario1-v1-001",
                               "towers-tunnel-s0-000", "towers-tunnel-s0-001"]
    assert {p.name.split("-")[1] for p in list_shards(out)} == {"p000", "p001"}  # both parts wrote
    assert len(list((tmp_path / "multirun").glob("*/campaign_summary.json"))) == 2


def test_a_converged_turbulent_run_records_its_errors(tmp_path):
    cfg = _compose(["scenario=scenario1", "scenario.dx=0.25", "speed=4.0", "cfd.engine.options.threads=1",
                    "schedule.flow_throughs=[30,1,0.02]", "+schedule.converge={targets:{u:0.05,k:0.6},min_average:2}",
                    "progress=false", f"paths.output_dir={tmp_path}"])
    diag = run(cfg)
    averaging = diag["extra"]["averaging"]
    assert averaging["converged"] is True and averaging["averaging_flow_throughs"] >= 2.0
    (sample,) = iter_samples(tmp_path / "flow.h5")
    assert sample.attrs["converged"] == 1 and sample.sampling_error["k"] <= 0.6 and sample.stderr is not None
    assert json.loads(sample.attrs["inflow"])["turbulence"]["profile"] == "uniform"  # the tunnel preset


def test_converge_without_flow_throughs_is_a_one_line_error(tmp_path):
    cfg = _compose(["scenario=scenario1", "+schedule.converge={targets:{k:0.1}}", f"paths.output_dir={tmp_path}"])
    with pytest.raises(CfdError, match="schedule.converge needs schedule.flow_throughs"):
        run(cfg)
    assert not (tmp_path / "flow.h5").exists()
