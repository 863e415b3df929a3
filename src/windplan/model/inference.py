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

from windplan.checks import check_number
from windplan.conventions import FIELD_CHANNELS
from windplan.data.errors import DataError
from windplan.data.stats import NormStats, targets_to_fields
from windplan.data.transforms import fit_grid, padded_shape, unfit_grid
from windplan.errors import WindplanError
from windplan.files import atomic_path
from windplan.geometry.rotation import fields_to_world, to_model_frame
from windplan.geometry.scene import Scene
from windplan.model.film_unet import FilmUNet
from windplan.model.schema import CHECKPOINT_FORMAT, CHECKPOINT_KEY, describe_checkpoint, normalise_inputs, sdf_limits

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
    window
        ``"auto"``: grids larger than the training grid (``stats.grid``) are predicted window by
        window (:func:`sliding_windows`), each of the training size, so that the network sees inputs
        of the size, and GroupNorm statistics of the kind, it was trained on; None: always the whole
        grid at once (as checkpoints without ``stats.grid`` are used); or a window ``(X, Y, Z)`` in
        cells (multiples of the network's :attr:`~FilmUNet.multiple`).
    overlap
        Fraction of a window shared with its neighbour along x and y, in [0, 1).
    blend
        Weights of overlapping windows (:data:`BLENDS`): ``gaussian`` (MONAI's importance map, sigma
        1/8 of the window) or ``triangle`` (linear from each window's centre to its edges).

    Inputs are kept inside the training range: the signed distance is clipped per height to the
    largest value training saw there (``stats.sdf_max``) and below at ``stats.sdf_min``, where the
    checkpoint records them.
    """

    def __init__(self, net: FilmUNet, stats: NormStats, dx: float, channels: Sequence[str] = FIELD_CHANNELS,
                 channels_last: bool = True, window: str | Sequence[int] | None = "auto", overlap: float = 0.5,
                 blend: str = "gaussian") -> None:
        self.memory_format = torch.channels_last_3d if channels_last else torch.contiguous_format
        self.net = net.eval().to(memory_format=self.memory_format)
        self.stats = stats
        self.dx = float(dx)
        self.channels = list(channels)
        overlap = check_number(overlap, "window overlap", minimum=0, maximum=1, strict_maximum=True, error=SurrogateError)
        if blend not in BLENDS:
            raise SurrogateError(f"unknown window blend {blend!r}; choose one of {BLENDS}")
        if window == "auto":
            window = None if stats.grid is None else tuple(stats.grid)
        elif window is not None:
            window = tuple(int(n) for n in window)
            if len(window) != 3 or any(n <= 0 or n % net.multiple for n in window):
                raise SurrogateError(f"window {list(window)} must be three positive multiples of {net.multiple} "
                                     f"(2^(depth-1) of the network)")
        self.window: tuple[int, int, int] | None = window  # type: ignore[assignment]
        self.overlap, self.blend = float(overlap), str(blend)

    def with_inference(self, **options: Any) -> Surrogate:
        """The same network and statistics with other inference options (``window``, ``overlap``, ``blend``,
        ``channels_last``); unnamed ones are kept."""
        kept = {"window": self.window, "overlap": self.overlap, "blend": self.blend,
                "channels_last": self.memory_format == torch.channels_last_3d}
        return Surrogate(self.net, self.stats, self.dx, self.channels, **{**kept, **options})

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
    def clip_inputs(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf`` ``(nx, ny, nz)`` [m] clipped to the training range (:func:`~windplan.model.schema.sdf_limits`;
        unchanged where the checkpoint does not record it); :func:`normalise_inputs` clips the same way, this
        copy lets identical windows of open terrain be found before the network runs."""
        out = np.asarray(sdf, dtype=np.float32)
        top, bottom = sdf_limits(self.stats, out.shape[2])
        if top is not None:
            out = np.minimum(out, top[None, None, :])
        if bottom is not None:
            out = np.maximum(out, np.float32(bottom))
        return out

    @torch.inference_mode()
    def _network(self, sdf: np.ndarray, speed: float) -> np.ndarray:
        """Physical fields ``(C, *grid)`` of a batch ``(B, *grid)`` of network-ready signed distances (padded
        to the multiple) -> ``(B, C, *grid)``."""
        x = torch.from_numpy(np.ascontiguousarray(sdf[:, None])).to(self.device)
        s = torch.full((x.shape[0],), float(speed), device=self.device)
        x = normalise_inputs(x, self.dx, self.stats).contiguous(memory_format=self.memory_format)
        pred_n = self.net(x, s / self.stats.speed_scale)
        return targets_to_fields(pred_n.float(), s, self.stats).cpu().numpy()

    def predict_model_frame(self, sdf: np.ndarray, speed: float) -> np.ndarray:
        """Fields ``(C, nx, ny, nz)`` [physical units, model frame] for a model-frame signed distance.

        Parameters
        ----------
        sdf
            ``(nx, ny, nz)`` signed distance [m] to the buildings, ground excluded, on a grid
            of spacing :attr:`dx` with the wind entering at x = 0 along +x.
        speed
            Incident speed [m/s].

        The signed distance is clipped to the training range (:meth:`clip_inputs`) and the grid padded
        to the network's multiple (with its largest value, "far") and the prediction cropped back; a
        grid larger than :attr:`window` goes through the network window by window
        (:func:`sliding_windows`). Solid cells are not zeroed here.
        """
        sdf = np.asarray(sdf, dtype=np.float32)
        if sdf.ndim != 3:
            raise SurrogateError(f"sdf must be (nx, ny, nz), got shape {sdf.shape}")
        sdf = self.clip_inputs(sdf)
        grid = padded_shape(sdf.shape, self.net.multiple)
        x = fit_grid(sdf[None], grid, float(sdf.max()))[0]
        if self.window is None or all(g <= w for g, w in zip(grid, self.window)):
            return unfit_grid(self._network(x[None], speed)[0], sdf.shape)
        window = tuple(min(g, w) for g, w in zip(grid, self.window))
        pred = sliding_windows(x, window, lambda batch: self._network(batch, speed), overlap=self.overlap,
                               blend=self.blend)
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


#: Blending weights of overlapping windows (see :func:`window_weights`).
BLENDS: tuple[str, ...] = ("gaussian", "triangle")


def window_starts(n: int, w: int, overlap: float) -> list[int]:
    """Start cells of windows of ``w`` cells covering ``n`` cells, neighbours sharing about ``overlap`` of a
    window; the last window ends at ``n`` (one window if ``w >= n``)."""
    if w >= n:
        return [0]
    step = max(1, round(w * (1.0 - overlap)))
    starts = list(range(0, n - w + 1, step))
    if starts[-1] != n - w:
        starts.append(n - w)
    return starts


def window_weights(window: Sequence[int], blend: str) -> np.ndarray:
    """``(X, Y, Z)`` float32 weights of one window's cells: ``gaussian`` (sigma = window / 8 about its centre,
    as MONAI's sliding_window_inference) or ``triangle`` (1 at the centre falling linearly to the edges), both
    along x and y only (every window spans the whole height) and never below 1e-3, so cells that only one
    window covers take its value."""
    axes = []
    for n in window[:2]:
        centre = (np.arange(n) + 0.5) - n / 2
        if blend == "gaussian":
            axes.append(np.exp(-0.5 * (centre / (0.125 * n)) ** 2))
        else:
            axes.append(1.0 - np.abs(centre) / (n / 2))
    w = axes[0][:, None] * axes[1][None, :]
    w = np.maximum(w / w.max(), 1e-3)
    return np.repeat(w[:, :, None], window[2], axis=2).astype(np.float32)


def sliding_windows(x: np.ndarray, window: Sequence[int], predict: Any, overlap: float = 0.5,
                    blend: str = "gaussian", batch: int = 4) -> np.ndarray:
    """Predict over ``x`` ``(X, Y, Z)`` window by window and blend the overlaps.

    ``predict`` maps a batch of inputs ``(B, *window)`` to outputs ``(B, C, *window)``; windows whose inputs
    are identical (e.g. clipped open terrain) go through it once. Returns ``(C, X, Y, Z)``: for every
    cell, the mean of the windows covering it weighted by :func:`window_weights`. ``window`` may not exceed
    ``x`` on any axis (a window as large as ``x`` is one pass over all of it).
    """
    shape = x.shape
    if any(w > n for w, n in zip(window, shape)):
        raise SurrogateError(f"window {list(window)} exceeds the grid {list(shape)}")
    boxes = [(i, j, k) for i in window_starts(shape[0], window[0], overlap)
             for j in window_starts(shape[1], window[1], overlap) for k in window_starts(shape[2], window[2], overlap)]
    crops = [x[i:i + window[0], j:j + window[1], k:k + window[2]] for i, j, k in boxes]
    unique: dict[bytes, int] = {}
    order = [unique.setdefault(c.tobytes(), len(unique)) for c in crops]
    firsts = {u: n for n, u in reversed(list(enumerate(order)))}
    outputs: list[np.ndarray] = []
    todo = [crops[firsts[u]] for u in range(len(unique))]
    for start in range(0, len(todo), batch):
        outputs.extend(predict(np.stack(todo[start:start + batch])))
    weights = window_weights(window, blend)
    acc = np.zeros((outputs[0].shape[0], *shape), dtype=np.float32)
    total = np.zeros(shape, dtype=np.float32)
    for (i, j, k), u in zip(boxes, order):
        sl = (slice(i, i + window[0]), slice(j, j + window[1]), slice(k, k + window[2]))
        acc[(slice(None), *sl)] += outputs[u] * weights
        total[sl] += weights
    return acc / total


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
