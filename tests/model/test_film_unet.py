"""Network tests: shapes, gradients, FiLM identity at init, grid errors, presets, a stored seeded reference.

Regenerate the reference (after a deliberate change of the architecture) with
``python tests/model/test_film_unet.py --regenerate``.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from windplan.model import PRESETS, FilmUNet, GridError, count_parameters
from windplan.model.blocks import FiLM

REFERENCE = Path(__file__).parent / "data" / "film_unet_reference.npz"


def reference_output() -> tuple[np.ndarray, np.ndarray]:
    """Input and output of a seeded width-4, depth-3 network whose FiLM projections are non-zero."""
    torch.manual_seed(0)
    net = FilmUNet(width=4, depth=3, emb_dim=8)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, FiLM):
                m.proj.weight.normal_(0.0, 0.1)
                m.proj.bias.normal_(0.0, 0.1)
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(2, 2, 8, 8, 4, generator=gen)
    with torch.no_grad():
        y = net(x, torch.tensor([0.3, 0.9]))
    return x.numpy(), y.numpy()


def test_output_shape_and_grid_errors():
    net = FilmUNet(width=4, depth=3, emb_dim=8)
    assert net.multiple == 4
    assert net(torch.zeros(2, 2, 8, 12, 4), torch.ones(2)).shape == (2, 4, 8, 12, 4)
    with pytest.raises(GridError, match=r"multiple of 4; pad it .* to \(8, 12, 8\)"):
        net(torch.zeros(1, 2, 8, 12, 6), torch.ones(1))
    with pytest.raises(GridError, match="input must be"):
        net(torch.zeros(1, 3, 8, 8, 8), torch.ones(1))


def test_every_parameter_gets_a_gradient():
    torch.manual_seed(0)
    net = FilmUNet(width=4, depth=3, emb_dim=8)
    # The zero-initialised FiLM projections block the gradient to the speed embedding at
    # step 0 by design; one training step later they are non-zero, as here.
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, FiLM):
                m.proj.weight.normal_(0.0, 0.1)
    net(torch.randn(2, 2, 8, 8, 4), torch.tensor([0.2, 0.8])).square().mean().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name


def test_film_starts_as_the_identity():
    film = FiLM(6, 8)
    h = torch.randn(3, 6, 4, 4, 2)
    assert torch.equal(film(h, torch.randn(3, 8)), h)
    net = FilmUNet(width=4, depth=3, emb_dim=8)
    x = torch.randn(1, 2, 8, 8, 4)
    with torch.no_grad():
        assert torch.equal(net(x, torch.tensor([0.1])), net(x, torch.tensor([0.9])))


def test_presets_have_the_advertised_sizes():
    assert 9.8e7 < count_parameters(FilmUNet(**PRESETS["paper"])) < 1.0e8
    assert count_parameters(FilmUNet(**PRESETS["cpu_small"])) < 1e6


def test_seeded_output_matches_the_stored_reference():
    ref = np.load(REFERENCE)
    x, y = reference_output()
    np.testing.assert_array_equal(x, ref["x"])
    np.testing.assert_allclose(y, ref["y"], rtol=1e-4, atol=1e-5)


if __name__ == "__main__" and "--regenerate" in sys.argv:
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    x, y = reference_output()
    np.savez_compressed(REFERENCE, x=x, y=y)
    print(f"wrote {REFERENCE}: output {y.shape}, torch {torch.__version__}")
