import numpy as np
import pytest
import torch

from windplan.data.datamodule import ShardDataModule
from windplan.data.dataset import read_model_frame
from windplan.geometry import Scene
from windplan.geometry.rotation import to_model_frame
from windplan.model import SurrogateError, load_surrogate
from windplan.model.metrics import normalised_l2
from windplan.model.module import SurrogateModule


def test_checkpoint_is_self_describing_and_round_trips(trained_checkpoint, shard_dir):
    ckpt = torch.load(trained_checkpoint, map_location="cpu", weights_only=True)
    desc = ckpt["windplan_surrogate"]
    assert desc["dx"] == 4.0 and desc["channels"] == ["u", "v", "w", "k"] and desc["net"]["width"] == 4
    assert len(desc["stats"]["mean"]) == 4
    module = SurrogateModule.load_from_checkpoint(trained_checkpoint, weights_only=True).eval()
    surrogate = load_surrogate(trained_checkpoint, channels=("u", "v", "w", "k"), dx=4.0)
    dm = ShardDataModule(shard_dir, multiple=4, val=2 / 12, test=2 / 12)
    dm.prepare_split()
    sdf, _, _ = read_model_frame(dm.split["val"][0])
    with torch.no_grad():
        speed = torch.tensor([3.0])
        expected = module.denormalise(module(torch.from_numpy(sdf)[None, None], speed), speed)[0].numpy()
    np.testing.assert_allclose(surrogate.predict_model_frame(sdf, 3.0), expected, rtol=1e-5, atol=1e-6)
    # The trained speed conditioning matters after training steps.
    assert not np.allclose(surrogate.predict_model_frame(sdf, 1.0), surrogate.predict_model_frame(sdf, 5.0))


def test_slim_file_loads_like_the_checkpoint(trained_checkpoint, tmp_path):
    surrogate = load_surrogate(trained_checkpoint)
    slim = load_surrogate(surrogate.save(tmp_path / "surrogate.pt"))
    sdf = np.random.default_rng(0).uniform(-4, 30, (8, 8, 4)).astype(np.float32)
    np.testing.assert_array_equal(slim.predict_model_frame(sdf, 4.0), surrogate.predict_model_frame(sdf, 4.0))
    assert (tmp_path / "surrogate.pt").stat().st_size < trained_checkpoint.stat().st_size


def test_bad_checkpoints_are_refused_clearly(trained_checkpoint, tmp_path):
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(trained_checkpoint.read_bytes()[: trained_checkpoint.stat().st_size // 2])
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"not a checkpoint" * 100)
    other = tmp_path / "other.ckpt"
    torch.save({"state_dict": {}}, other)
    for path, message in [(truncated, "truncated or corrupt"), (garbage, "truncated or corrupt"),
                          (other, "not a windplan surrogate"), (tmp_path / "missing.ckpt", "does not exist")]:
        with pytest.raises(SurrogateError, match=message):
            load_surrogate(path)
    with pytest.raises(SurrogateError, match=r"channels \['u', 'v', 'w', 'k'\], not the requested \['u', 'v', 'w'\]"):
        load_surrogate(trained_checkpoint, channels=("u", "v", "w"))
    with pytest.raises(SurrogateError, match="grid spacing 4.0 m, not the requested 2.0 m"):
        load_surrogate(trained_checkpoint, dx=2.0)


def _scene(dx: float = 4.0) -> Scene:
    occ = np.zeros((12, 12, 6), dtype=bool)
    occ[3:6, 6:9, :3] = True
    occ[8:10, 2:4, :5] = True
    return Scene(occ, dx=dx, name="two-blocks")


def test_predict_returns_world_frame_fields_with_solids_zeroed(trained_checkpoint):
    surrogate = load_surrogate(trained_checkpoint)
    scene = _scene()
    out = surrogate.predict(scene, speed=4.0, wind_from_deg=180.0)  # wind from the south: flows along +y
    assert out.shape == (4, 12, 12, 6) and out.dtype == np.float32
    assert (out[:, scene.occupancy] == 0).all() and (out[3] >= 0).all()
    # A 90-degree turn of a square grid is exact: the world field is the model field turned,
    # with world (u, v) = R(90) (u, v)_model = (-v, u)_model.
    model = to_model_frame(scene, 180.0)
    pm = surrogate.predict_model_frame(model.sdf(), 4.0)
    pm[:, model.occupancy] = 0.0
    turn = lambda a: np.rot90(a, k=1, axes=(0, 1))
    np.testing.assert_allclose(out[0], turn(-pm[1]), atol=1e-5)
    np.testing.assert_allclose(out[1], turn(pm[0]), atol=1e-5)
    np.testing.assert_allclose(out[2], turn(pm[2]), atol=1e-5)
    assert not surrogate.predict(scene, 0.0, 270.0).any()  # still air is exact


def test_predict_refuses_another_spacing_and_bad_speeds(trained_checkpoint):
    surrogate = load_surrogate(trained_checkpoint)
    with pytest.raises(SurrogateError, match="spacing 2.0 m but this surrogate was trained at 4.0 m"):
        surrogate.predict(_scene(dx=2.0), 4.0, 270.0)
    with pytest.raises(SurrogateError, match="speed must be"):
        surrogate.predict(_scene(), float("nan"), 270.0)


def test_normalised_l2_is_the_paper_metric():
    target = torch.randn(3, 4, 4, 4, 2)
    fluid = torch.ones(3, 1, 4, 4, 2)
    fluid[:, :, 0] = 0
    assert torch.allclose(normalised_l2(torch.zeros_like(target), target, fluid)[0], torch.ones(3))
    assert torch.allclose(normalised_l2(target, target, fluid)[0], torch.zeros(3))
    assert torch.allclose(normalised_l2(2 * target, target, fluid, [3])[0], torch.ones(3))
    # Solid and padding cells never count; still air has no relative error.
    noisy = target.clone()
    noisy[:, :, 0] += 100.0
    assert torch.allclose(normalised_l2(noisy, target, fluid)[0], torch.zeros(3))
    nl2, valid = normalised_l2(target, torch.zeros_like(target), fluid)
    assert not valid.any() and (nl2 == 0).all()


def test_loss_ignores_solids_and_padding(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=4)
    dm.setup("fit")
    module = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8)
    batch = next(iter(dm.train_dataloader()))
    pred = torch.randn_like(batch["fields"])
    changed = batch["fields"].clone()
    changed[batch["fluid"].expand_as(changed) == 0] = 1e3
    speed = batch["speed"]
    assert torch.equal(module._loss(pred, batch["fields"], batch["fluid"], speed), module._loss(pred, changed, batch["fluid"], speed))


def test_loss_weights_pick_the_channels_that_count(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=4)
    dm.setup("fit")
    only_k = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, loss_weights=[0, 0, 0, 1])
    equal = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8)
    batch = next(iter(dm.train_dataloader()))
    speed, fluid = batch["speed"], batch["fluid"]
    pred = equal.normalise(batch["fields"], speed)  # exact everywhere ...
    pred[:, :3] += 1.0  # ... but wrong in u, v, w
    assert float(equal._loss(pred, batch["fields"], fluid, speed)) > 0.5
    assert float(only_k._loss(pred, batch["fields"], fluid, speed)) == pytest.approx(0.0, abs=1e-9)
    for bad in ([1, 1, 1], [1, 1, 1, -1], [0, 0, 0, 0]):
        with pytest.raises(ValueError, match="loss_weights must be 4 numbers >= 0"):
            SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, loss_weights=bad)


def test_the_relative_loss_is_the_squared_per_channel_nl2(shard_dir):
    from windplan.model.metrics import normalised_l2

    dm = ShardDataModule(shard_dir, multiple=4)
    dm.setup("fit")
    module = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, loss="relative")
    batch = next(iter(dm.train_dataloader()))
    speed, fluid, fields = batch["speed"], batch["fluid"], batch["fields"]
    exact = module.normalise(fields, speed)
    assert float(module._loss(exact, fields, fluid, speed)) == pytest.approx(0.0, abs=1e-6)
    # a prediction 10 % too large everywhere: every channel's nl2 is 0.1, so the loss is about 0.1^2
    scaled = module.normalise(fields * 1.1, speed)
    nl2 = torch.stack([normalised_l2(module.denormalise(scaled, speed), fields, fluid, [c])[0] for c in range(4)], 1)
    assert torch.allclose(nl2, torch.full_like(nl2, 0.1), atol=2e-3)
    assert float(module._loss(scaled, fields, fluid, speed)) == pytest.approx(0.01, rel=0.05)
    with pytest.raises(ValueError, match="unknown loss 'huber'"):
        SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, loss="huber")
