import csv
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir

from windplan.model import load_surrogate
from windplan.tasks.train import run

REPO = Path(__file__).resolve().parents[2]
CONF_DIR = REPO / "conf"


def _compose(overrides, return_hydra_config=False):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=overrides, return_hydra_config=return_hydra_config)


def _tiny(shard_dir, out, *extra):
    # W&B is the default tracker; the tests read the CSV logger's files unless they ask for W&B.
    logger = [] if any(e.startswith("logger=") for e in extra) else ["logger=csv"]
    return ["debug=fast", f"data.data_dir={shard_dir}", "data.val=0.17", "data.test=0.17", f"paths.output_dir={out}",
            "model.width=4", "model.depth=3", "model.emb_dim=8", *logger, *extra]


def test_a_few_real_training_steps_then_eval(shard_dir, tmp_path):
    train_dir = tmp_path / "train"
    result = run(_compose(_tiny(shard_dir, train_dir, "trainer.limit_train_batches=3")))
    for key in ("train/loss", "val/nl2", "val/nl2_u", "val/nl2_k", "test/nl2", "test/nl2_w"):
        assert np.isfinite(result[key]), key
    best = Path(result["best_model_path"])
    assert best == train_dir / "checkpoints" / "best.ckpt" and (train_dir / "checkpoints" / "last.ckpt").is_file()
    assert json.loads((train_dir / "metrics.json").read_text())["val/nl2"] == result["val/nl2"]
    with open(next(train_dir.glob("csv/version_*/metrics.csv"))) as fh:
        rows = list(csv.DictReader(fh))
    assert any(r.get("val/nl2") for r in rows) and any(r.get("train/loss") for r in rows)
    assert load_surrogate(best, dx=4.0).net.config["width"] == 4

    eval_dir = tmp_path / "eval"
    summary = run(_compose(_tiny(shard_dir, eval_dir, "mode=eval", f"ckpt_path={best}")))
    assert summary["n_samples"] == 2 and summary["zero"]["nl2"] == pytest.approx(1.0)
    assert summary["scaled_mean"]["nl2"] < summary["zero"]["nl2"]
    assert set(summary["model"]) == {"nl2", "nl2_u", "nl2_v", "nl2_w", "nl2_k"}
    for name in ("eval.json", "eval.md", "per_sample.csv", "prediction.png"):
        assert (eval_dir / name).stat().st_size > 0, name
    assert "| scaled_mean |" in (eval_dir / "eval.md").read_text()


def test_wandb_offline_writes_a_local_run_with_images(shard_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    run(_compose(_tiny(shard_dir, tmp_path, "logger=wandb", "test_after_fit=false")))
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 1 and list(runs[0].glob("run-*.wandb"))
    assert list(runs[0].glob("files/media/images/val/slices_*.png"))


def _train_py(args, tmp_path, timeout=240):
    env = dict(os.environ, WANDB_MODE="offline", HYDRA_FULL_ERROR="1", PYTHONWARNINGS="ignore")
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_multirun_sweeps_widths(shard_dir, tmp_path):
    args = [a for a in _tiny(shard_dir, "x") if not a.startswith(("paths.output_dir", "model.width"))]
    _train_py(["-m", *args, "model.width=4,6", "test_after_fit=false", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
              tmp_path)
    widths = [load_surrogate(tmp_path / "sweep" / str(n) / "checkpoints" / "best.ckpt").net.config["width"]
              for n in (0, 1)]
    assert widths == [4, 6]


def test_ddp_with_two_cpu_processes(shard_dir, tmp_path):
    args = [a for a in _tiny(shard_dir, "x") if not a.startswith("paths.output_dir")]
    run_dir = tmp_path / "ddp"
    proc = _train_py([*args, "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2",
                      f"hydra.run.dir={run_dir}"], tmp_path)
    text = proc.stdout + proc.stderr
    assert "distributed_backend=gloo" in text and "All distributed processes registered" in text
    assert (run_dir / "checkpoints" / "best.ckpt").is_file()
    assert np.isfinite(json.loads((run_dir / "metrics.json").read_text())["test/nl2"])


def test_configs_compose_for_every_preset():
    cfg = _compose(["experiment=paper", "paths.output_dir=unused"])
    assert (cfg.model.width, cfg.model.depth, cfg.trainer.strategy) == (36, 6, "ddp")
    assert (cfg.data.val, cfg.data.test) == (256, 64) and cfg.logger.wandb.offline and not cfg.logger.wandb.log_model
    default = _compose(["paths.output_dir=unused"])
    assert "wandb" in default.logger and default.logger.wandb.offline  # W&B by default, offline by default
    cfg = _compose(["hparams_search=optuna", "paths.output_dir=unused"], return_hydra_config=True)
    assert cfg.hydra.sweeper._target_.endswith("OptunaSweeper") and "model.lr" in cfg.hydra.sweeper.params


def test_train_config_shape_follows_house_style():
    raw = yaml.safe_load((CONF_DIR / "train.yaml").read_text())
    assert raw["defaults"][0] == "_self_"
    defaults = inspect.signature(L.Trainer.__init__).parameters
    for name in ("cpu", "ddp"):
        spec = yaml.safe_load((CONF_DIR / "trainer" / f"{name}.yaml").read_text())
        for key, value in spec.items():
            if key in ("_target_", "defaults") or (name, key) == ("ddp", "num_nodes"):  # listed for overrides
                continue
            assert defaults[key].default != value, f"trainer/{name}.yaml repeats the default {key}={value}"
    assert "api_key" not in (CONF_DIR / "logger" / "wandb.yaml").read_text().lower().replace("wandb_api_key", "")


def test_noise_aware_training_logs_the_noise_floor_beside_the_error(noisy_shard_dir, tmp_path):
    result = run(_compose(_tiny(noisy_shard_dir, tmp_path / "train", "trainer.limit_train_batches=2",
                                "model.noise=inverse_variance", "model.unconverged_k=mask", "test_after_fit=false")))
    assert np.isfinite(result["val/nl2"]) and 0 < result["val/floor_nl2"] < result["val/nl2"]
    assert 0.02 < result["val/floor_nl2_u"] < 0.1  # along the wind: 0.2 sqrt(2k/3) per cell, about 5 % of u
    assert load_surrogate(result["best_model_path"]).net.config["width"] == 4  # it loads as any other


def test_noise_aware_training_on_schema_1_data_is_refused_in_one_line(v1_shard_dir, tmp_path):
    from windplan.data import DataError

    with pytest.raises(DataError) as err:
        run(_compose(_tiny(v1_shard_dir, tmp_path, "model.noise=inverse_variance")))
    assert "\n" not in str(err.value) and "schema v1" in str(err.value) and "model.noise=none" in str(err.value)


def test_evaluation_reports_the_noise_floor_for_a_checkpoint_trained_without_errors(trained_checkpoint,
                                                                                    noisy_shard_dir, v1_shard_dir,
                                                                                    tmp_path):
    from windplan.data.datamodule import ShardDataModule
    from windplan.data.dataset import read_model_frame_sample

    summary = run(_compose(_tiny(noisy_shard_dir, tmp_path / "noisy", "mode=eval", f"ckpt_path={trained_checkpoint}")))
    dm = ShardDataModule(noisy_shard_dir, multiple=4, val=0.17, test=0.17)
    dm.prepare_split()
    floors = []
    for ref in dm.split["test"]:
        s = read_model_frame_sample(ref, stderr=True)
        fluid = s.fluid[None]
        floors.append(np.linalg.norm((s.stderr * fluid).ravel()) / np.linalg.norm((s.fields * fluid).ravel()))
    assert summary["n_with_errors"] == summary["n_samples"] == len(floors) == 2
    assert summary["noise_floor"]["nl2"] == pytest.approx(np.mean(floors), rel=1e-4)
    assert summary["model_vs_mean"]["nl2"] < summary["model"]["nl2"]
    text = (tmp_path / "noisy" / "eval.md").read_text()
    assert "| noise_floor |" in text and "| model_vs_mean |" in text
    # The same checkpoint on data without sampling errors: the same kind of result, the floor unknown.
    summary = run(_compose(_tiny(v1_shard_dir, tmp_path / "v1", "mode=eval", f"ckpt_path={trained_checkpoint}")))
    assert np.isfinite(summary["model"]["nl2"]) and np.isnan(summary["noise_floor"]["nl2"])
    assert "No sample carries sampling errors (shard schema v1)" in (tmp_path / "v1" / "eval.md").read_text()


def test_the_dataset_v3_experiments_train_noise_aware_and_resume(noisy_shard_dir, tmp_path):
    for name in ("tunnel_v3", "city_v3"):
        cfg = _compose([f"experiment={name}", "paths.output_dir=unused"])
        assert cfg.data.data_dir.endswith("dataset-v3") and cfg.data.cache == "memory" and cfg.threads == 1
        assert cfg.model.noise == "inverse_variance" and cfg.model.channels_last and cfg.data.k_transform == "sqrt"
    # One command to train, the same command with ckpt_path to go on from where it stopped.
    args = ["experiment=city_v3", "data.dx=null", "data.heldout_geometries=[]", "data.heldout_families=[]",
            "model.width=4", "model.depth=3", "model.emb_dim=8", "trainer.max_time=null", "test_after_fit=false",
            "+trainer.limit_train_batches=2", "+trainer.limit_val_batches=1", "callbacks.progress_bar.refresh_rate=0"]
    first = run(_compose([*args, f"data.data_dir={noisy_shard_dir}", "data.val=0.17", "data.test=0.17",
                          f"paths.output_dir={tmp_path / 'a'}", "trainer.max_epochs=1"]))
    last = tmp_path / "a" / "checkpoints" / "last.ckpt"
    assert np.isfinite(first["val/floor_nl2"]) and last.is_file()
    second = run(_compose([*args, f"data.data_dir={noisy_shard_dir}", "data.val=0.17", "data.test=0.17",
                           f"paths.output_dir={tmp_path / 'b'}", "trainer.max_epochs=2", f"ckpt_path={last}"]))
    import torch

    resumed = torch.load(tmp_path / "b" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert resumed["epoch"] == 1 and resumed["global_step"] == 4 and np.isfinite(second["val/nl2"])
