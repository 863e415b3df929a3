"""Load a trained surrogate with one call and predict wind over a scene, in the world frame.

::

    from windplan.model import load_surrogate
    surrogate = load_surrogate("outputs/train/.../checkpoints/best.ckpt", dx=scene.dx)
    fields = surrogate.predict(scene, speed=5.0, wind_from_deg=225.0)   # (4, nx, ny, nz)

Checkpoints are read with ``torch.load(..., weights_only=True)``: nothing in them is
executed, and everything the surrogate needs (network size, normalisation statistics,
grid spacing, channel names) is plain data inside them.
"""

from __future__ import annotations

import logging
import math
import os
import pickle
import re
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from windplan.conventions import FIELD_CHANNELS
from windplan.data.errors import DataError
from windplan.data.stats import NormStats, targets_to_fields
from windplan.data.transforms import fit_grid, padded_shape, unfit_grid
from windplan.errors import WindplanError
from windplan.files import atomic_path
from windplan.geometry.rotation import fields_to_world, to_model_frame
from windplan.geometry.scene import Scene
from windplan.model.film_unet import FilmUNet
from windplan.model.schema import CHECKPOINT_FORMAT, CHECKPOINT_KEY, describe_checkpoint, normalise_inputs

log = logging.getLogger(__name__)


class SurrogateError(WindplanError, ValueError):
    """A checkpoint that cannot serve: unreadable, truncated, not a surrogate, or made for
    other channels or another grid spacing than asked for."""


class Surrogate:
    """A trained FiLM U-Net with its statistics, ready to predict.

    Parameters
    ----------
    net
        The network (weights loaded).
    stats
        Normalisation statistics of its training split.
    dx
        Grid spacing [m] it was trained on.
    channels
        Output channel names (u, v, w, k).
    channels_last
        Run in the ``channels_last_3d`` memory layout: about twice as fast on this CPU at
        256 x 256 x 80 (oneDNN convolutions skip their layout reorders; see bench/model.py).
    """

    def __init__(self, net: FilmUNet, stats: NormStats, dx: float, channels: Sequence[str] = FIELD_CHANNELS,
                 channels_last: bool = True) -> None:
        self.memory_format = torch.channels_last_3d if channels_last else torch.contiguous_format
        self.net = net.eval().to(memory_format=self.memory_format)
        self.stats = stats
        self.dx = float(dx)
        self.channels = list(channels)

    @property
    def device(self) -> torch.device:
        return next(self.net.parameters()).device

    def to(self, device: str | torch.device) -> Surrogate:
        self.net.to(device)
        return self

    def describe(self) -> dict[str, Any]:
        """The plain-data description stored in checkpoints (:func:`~windplan.model.schema.describe_checkpoint`)."""
        return describe_checkpoint(self.net.config, self.stats, self.dx, self.channels)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a slim surrogate file (description and weights, no optimizer state) that
        :func:`load_surrogate` reads like a training checkpoint."""
        path = Path(path)
        with atomic_path(path) as tmp:
            torch.save({CHECKPOINT_KEY: self.describe(),
                        "state_dict": {f"net.{k}": v.cpu() for k, v in self.net.state_dict().items()}}, tmp)
        return path

    # --- prediction ----------------------------------------------------------------------
    @torch.inference_mode()
    def predict_model_frame(self, sdf: np.ndarray, speed: float) -> np.ndarray:
        """Fields ``(C, nx, ny, nz)`` [physical units, model frame] for a model-frame signed distance.

        Parameters
        ----------
        sdf
            ``(nx, ny, nz)`` signed distance [m] to the buildings, ground excluded, on a grid
            of spacing :attr:`dx` with the wind entering at x = 0 along +x.
        speed
            Incident speed [m/s].

        The grid is padded to the network's multiple (signed distance with its largest
        value, "far") and the prediction cropped back; solid cells are not zeroed here.
        """
        sdf = np.asarray(sdf, dtype=np.float32)
        if sdf.ndim != 3:
            raise SurrogateError(f"sdf must be (nx, ny, nz), got shape {sdf.shape}")
        grid = padded_shape(sdf.shape, self.net.multiple)
        x = torch.from_numpy(fit_grid(sdf[None], grid, float(sdf.max())))[None].to(self.device)
        s = torch.tensor([float(speed)], device=self.device)
        x = normalise_inputs(x, self.dx, self.stats).contiguous(memory_format=self.memory_format)
        pred_n = self.net(x, s / self.stats.speed_scale)
        pred = targets_to_fields(pred_n.float(), s, self.stats)[0].cpu().numpy()
        return unfit_grid(pred, sdf.shape)

    def predict(self, scene: Scene, speed: float, wind_from_deg: float) -> np.ndarray:
        """Time-averaged wind over ``scene`` for an incident ``speed`` from ``wind_from_deg``.

        Parameters
        ----------
        scene
            World-frame scene (``rotation_deg`` 0) with spacing :attr:`dx`.
        speed
            Incident free-stream speed [m/s], >= 0.
        wind_from_deg
            Meteorological direction the wind blows from [deg] (270: from the west, along +x).

        Returns
        -------
        ``(4, nx, ny, nz)`` float32: u, v, w [m/s, world frame], k [m^2/s^2]; 0 in solid
        cells, k clipped at 0 (a kinetic energy). Still air (speed 0) is exactly zero,
        as the CFD stage writes it.
        """
        if not isinstance(scene, Scene):
            raise SurrogateError(f"predict needs a windplan Scene, got {type(scene).__name__}")
        if not math.isclose(scene.dx, self.dx, rel_tol=1e-6):
            raise SurrogateError(f"scene {scene.name!r} has spacing {scene.dx} m but this surrogate was trained "
                                 f"at {self.dx} m; resample the scene or use a surrogate trained at {scene.dx} m")
        speed = float(speed)
        if not math.isfinite(speed) or speed < 0:
            raise SurrogateError(f"speed must be a finite number >= 0 m/s, got {speed!r}")
        if speed == 0.0:
            return np.zeros((len(self.channels), *scene.shape), dtype=np.float32)
        if speed > self.stats.speed_max * 1.05 or speed < self.stats.speed_min * 0.95:
            log.warning("speed %.2f m/s lies outside the training range [%.2f, %.2f] m/s: the surrogate extrapolates",
                        speed, self.stats.speed_min, self.stats.speed_max)
        model = to_model_frame(scene, wind_from_deg)
        fields = self.predict_model_frame(model.sdf(), speed)
        fields[:, model.occupancy] = 0.0
        world = fields_to_world(fields, model)
        # Interpolating rotated fields blends solid zeros into fluid cells and back: re-mask on the world grid.
        world[:, scene.occupancy] = 0.0
        if "k" in self.channels:
            k = self.channels.index("k")
            world[k] = np.maximum(world[k], 0.0)
        return world


def _first_sentence(exc: BaseException) -> str:
    """The first sentence of an exception's message, without terminal colour codes."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip()
    return re.split(r"(?<=[.!?])\s|\n", text, maxsplit=1)[0] or "no message"


def read_checkpoint(path: str | os.PathLike[str]) -> Any:
    """The content of a PyTorch checkpoint, read with ``weights_only=True`` (tensors and plain data only).

    Raises
    ------
    SurrogateError
        A missing, empty, truncated or corrupt file, or one holding other Python objects
        (never loaded: unpickling them could run code). One line, naming the file.
    """
    path = Path(path)
    if not path.is_file():
        raise SurrogateError(f"checkpoint {path} does not exist")
    if path.stat().st_size == 0:
        raise SurrogateError(f"checkpoint {path} is empty (0 bytes): an interrupted copy or save? "
                             f"copy it again or re-train")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        # torch's own message suggests loading without weights_only, which can run arbitrary code: never pass it on.
        if "global" in str(exc):  # the file names a class or function that unpickling would import and call
            raise SurrogateError(f"checkpoint {path} holds Python objects besides tensors and plain data, which "
                                 f"windplan never loads (they could run code)") from None
        raise SurrogateError(f"cannot read checkpoint {path}: not a PyTorch file of tensors and plain data "
                             f"(truncated or corrupt?)") from None
    except (RuntimeError, EOFError, OSError, KeyError, zipfile.BadZipFile, ValueError) as exc:
        raise SurrogateError(f"cannot read checkpoint {path}: not a complete PyTorch file (truncated or "
                             f"corrupt?) ({type(exc).__name__}: {_first_sentence(exc)})") from None


def load_surrogate(
    path: str | os.PathLike[str],
    channels: Sequence[str] | None = None,
    dx: float | None = None,
    device: str | torch.device = "cpu",
) -> Surrogate:
    """Load a surrogate from a training checkpoint or a file from :meth:`Surrogate.save`.

    Parameters
    ----------
    path
        The ``.ckpt`` / ``.pt`` file.
    channels
        Channels the caller needs, in order (e.g. ``("u", "v", "w", "k")``); None accepts any.
    dx
        Grid spacing [m] the caller needs; None accepts any.
    device
        Where to put the network.

    Raises
    ------
    SurrogateError
        If the file is missing, truncated or corrupt, is not a windplan surrogate, or was
        made for other channels or another spacing than asked for.
    """
    path = Path(path)
    ckpt = read_checkpoint(path)
    if not isinstance(ckpt, dict) or CHECKPOINT_KEY not in ckpt or "state_dict" not in ckpt:
        raise SurrogateError(f"{path} is not a windplan surrogate checkpoint (no {CHECKPOINT_KEY!r} entry)")
    desc = ckpt[CHECKPOINT_KEY]
    if desc.get("format") != CHECKPOINT_FORMAT:
        raise SurrogateError(f"{path} has surrogate format {desc.get('format')!r}; this windplan reads "
                             f"format {CHECKPOINT_FORMAT}")
    try:
        stats = NormStats.from_dict(desc["stats"])
        net = FilmUNet(**desc["net"])
        file_dx, file_channels = float(desc["dx"]), [str(c) for c in desc["channels"]]
    except (KeyError, TypeError, DataError) as exc:
        raise SurrogateError(f"{path}: malformed surrogate description: {exc}") from exc
    if channels is not None and list(channels) != file_channels:
        raise SurrogateError(f"{path} predicts channels {file_channels}, not the requested {list(channels)}")
    if dx is not None and not math.isclose(float(dx), file_dx, rel_tol=1e-6):
        raise SurrogateError(f"{path} was trained at grid spacing {file_dx} m, not the requested {float(dx)} m")
    weights = {k[len("net."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    try:
        net.load_state_dict(weights)
    except RuntimeError as exc:
        raise SurrogateError(f"{path}: weights do not match the described network: {str(exc).splitlines()[0]}") from exc
    return Surrogate(net, stats, file_dx, file_channels).to(device)
