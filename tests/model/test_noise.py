"""Noise-aware training: the targets' sampling errors weight the loss."""

import numpy as np
import pytest
import torch

from windplan.data.datamodule import ShardDataModule
from windplan.data.stats import stderr_to_targets
from windplan.model.module import SurrogateModule


def _batch(noisy_shard_dir, **module_options):
    dm = ShardDataModule(noisy_shard_dir, multiple=4, val=2 / 12, test=2 / 12, batch_size=4, stderr=True,
                         augment=False, k_transform=module_options.pop("k_transform", "linear"))
    dm.setup("fit")
    module = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, **module_options)
    return module, next(iter(dm.train_dataloader()))


def test_inverse_variance_weights_discount_the_cells_the_cfd_did_not_pin_down(noisy_shard_dir):
    module, batch = _batch(noisy_shard_dir, noise="inverse_variance", noise_tau=0.1)
    fields, fluid, speed = batch["fields"], batch["fluid"], batch["speed"]
    exact = module.normalise(fields, speed)
    # Two equal errors of 1 (normalised units), one in a cell of tiny sampling error, one in a cell of huge error.
    se = torch.zeros_like(fields)
    quiet, loud = (0, 0, 2, 3, 1), (0, 0, 10, 8, 1)
    assert fluid[0, 0, 2, 3, 1] == 1 and fluid[0, 0, 10, 8, 1] == 1
    se[loud] = 1e3 * float(speed[0])
    batch = dict(batch, stderr=se)
    weights = module._noise_weights(batch)
    assert float(weights[quiet]) == 1.0 and float(weights[loud]) < 1e-6
    pred = exact.clone()
    pred[quiet] += 1.0
    on_quiet = float(module._loss(pred, fields, fluid, speed, weights))
    pred = exact.clone()
    pred[loud] += 1.0
    on_loud = float(module._loss(pred, fields, fluid, speed, weights))
    assert on_quiet > 0 and on_loud < 1e-6 * on_quiet
    # With every error zero the weights are 1: the plain mse, exactly.
    batch["stderr"] = torch.zeros_like(fields)
    plain = SurrogateModule(module.hparams.stats, module.hparams.dx, width=4, depth=3, emb_dim=8)
    pred = exact + 0.3 * torch.randn_like(exact)
    assert float(module._loss(pred, fields, fluid, speed, module._noise_weights(batch))) == pytest.approx(
        float(plain._loss(pred, fields, fluid, speed)), rel=1e-6)


def test_unconverged_k_is_masked_and_only_k(noisy_shard_dir):
    module, batch = _batch(noisy_shard_dir, unconverged_k="mask")
    fields, fluid, speed = batch["fields"], batch["fluid"], batch["speed"]
    batch = dict(batch, converged=torch.tensor([0, 1, 1, -1]))
    weights = module._noise_weights(batch)
    assert (weights[0, 3] == 0).all() and (weights[0, :3] == 1).all() and (weights[1:] == 1).all()
    exact = module.normalise(fields, speed)
    pred = exact.clone()
    pred[0, 3] += 1.0  # wrong k only in the unconverged sample
    assert float(module._loss(pred, fields, fluid, speed, weights)) == pytest.approx(0.0, abs=1e-9)
    pred[1, 3] += 1.0
    assert float(module._loss(pred, fields, fluid, speed, weights)) > 0.01


def test_errors_in_target_units_follow_the_k_transform():
    from windplan.data.stats import NormStats

    stats = NormStats(mean=[0, 0, 0, 0], std=[2.0, 1.0, 1.0, 0.5], sdf_scale=1, height_scale=1, speed_scale=1,
                      speed_min=1, speed_max=1, n_samples=1, k_transform="sqrt")
    fields = torch.tensor([[1.0, 0.0, 0.0, 4.0], [1.0, 0.0, 0.0, 0.0]]).view(2, 4, 1, 1, 1)
    se = torch.tensor([[0.2, 0.1, 0.1, 0.04], [0.2, 0.1, 0.1, 0.09]]).view(2, 4, 1, 1, 1)
    out = stderr_to_targets(se, fields, torch.tensor([2.0, 2.0]), stats).flatten(1)
    # u: 0.2 / U / std; k: about d sqrt(k) = se / (2 sqrt(k)) for a small error, sqrt(se)/2 at k = 0.
    assert float(out[0, 0]) == pytest.approx(0.2 / 2 / 2.0)
    kk, sk = 4.0 / 4, 0.04 / 4
    assert float(out[0, 3]) == pytest.approx(0.5 * (np.sqrt(kk + sk) - np.sqrt(kk - sk)) / 0.5, rel=1e-5)
    assert float(out[0, 3]) == pytest.approx(sk / (2 * np.sqrt(kk)) / 0.5, rel=1e-3)
    assert float(out[1, 3]) == pytest.approx(0.5 * np.sqrt(0.09 / 4) / 0.5, rel=1e-5) and torch.isfinite(out).all()


def test_noise_aware_modules_say_what_they_need(noisy_shard_dir):
    module, batch = _batch(noisy_shard_dir, noise="inverse_variance")
    with pytest.raises(ValueError, match="needs batches with the targets' sampling errors"):
        module._noise_weights({k: v for k, v in batch.items() if k != "stderr"})
    stats = module.hparams.stats
    for bad, match in [({"noise": "bayes"}, "noise must be one of"), ({"noise_tau": 0.0}, "noise_tau must be > 0"),
                       ({"noise": "inverse_variance", "loss": "relative"}, "takes noise=none")]:
        with pytest.raises(ValueError, match=match):
            SurrogateModule(stats, 4.0, width=4, depth=3, emb_dim=8, **bad)
