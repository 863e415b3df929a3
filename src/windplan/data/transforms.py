"""Array transforms shared by training and inference: fitting a grid to the network, mirroring.

Arrays are channel-first ``(C, nx, ny, nz)`` in model-frame axis order (see
:mod:`windplan.conventions`): x along the wind, y across, z up.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from windplan.data.errors import DataError


def padded_shape(shape: Sequence[int], multiple: int, target: Sequence[int] | None = None) -> tuple[int, int, int]:
    """The grid a network with downsampling factor ``multiple`` takes for a sample of ``shape``.

    ``target`` (if given) is used as it is after checking it is a multiple; otherwise each
    axis is rounded up to the next multiple of ``multiple``.
    """
    if multiple < 1:
        raise DataError(f"multiple must be a positive integer, got {multiple}")
    if target is not None:
        out = tuple(int(n) for n in target)
        if len(out) != 3 or any(n <= 0 or n % multiple for n in out):
            raise DataError(f"grid {list(target)} must be three positive multiples of {multiple} "
                            f"(2^(depth-1) of the network)")
        return out  # type: ignore[return-value]
    return tuple(-(-int(n) // multiple) * multiple for n in shape)  # type: ignore[return-value]


def _crop_slices(shape: Sequence[int], out: Sequence[int]) -> tuple[slice, slice, slice]:
    """Slices keeping the upstream end in x, the ground in z and the centre in y (so a y-mirror commutes)."""
    (nx, ny, nz), (ox, oy, oz) = shape, out
    y0 = max(ny - oy, 0) // 2
    return slice(0, min(nx, ox)), slice(y0, y0 + min(ny, oy)), slice(0, min(nz, oz))


def fit_grid(array: np.ndarray, out: Sequence[int], fill: float) -> np.ndarray:
    """Crop and/or pad a ``(C, nx, ny, nz)`` array to ``(C, *out)``.

    Cropping keeps the inlet (x = 0), the ground (z = 0) and the middle of y; padding adds
    ``fill`` at the high end of each axis, so the inlet and the ground stay where the
    network learned them.
    """
    sx, sy, sz = _crop_slices(array.shape[1:], out)
    cropped = array[:, sx, sy, sz]
    pad = [(0, 0)] + [(0, o - n) for n, o in zip(cropped.shape[1:], out)]
    if any(p[1] for p in pad):
        cropped = np.pad(cropped, pad, mode="constant", constant_values=fill)
    return np.ascontiguousarray(cropped)


def unfit_grid(array: np.ndarray, shape: Sequence[int]) -> np.ndarray:
    """Inverse of :func:`fit_grid` for predictions: ``(C, *fitted)`` back to ``(C, *shape)``.

    Cells cropped away by :func:`fit_grid` had no prediction and are returned as 0.
    """
    fitted = array.shape[1:]
    sx, sy, sz = _crop_slices(shape, fitted)
    out = np.zeros((array.shape[0], *shape), dtype=array.dtype)
    out[:, sx, sy, sz] = array[:, : sx.stop - sx.start, : sy.stop - sy.start, : sz.stop - sz.start]
    return out


def mirror_y(sdf: np.ndarray, fields: np.ndarray, fluid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mirror a model-frame sample across the plane ``y = centre``: a symmetry of the flow problem.

    The inflow profile and the side boundaries are symmetric in y, so the mirrored
    geometry has the mirrored flow: every array is reversed along y and the cross-stream
    velocity v changes sign; u, w and k keep theirs. Mirroring twice is the identity.

    Parameters
    ----------
    sdf, fluid
        ``(nx, ny, nz)`` signed distance [m] and fluid mask.
    fields
        ``(4, nx, ny, nz)`` u, v, w [m/s], k [m^2/s^2] in the model frame.
    """
    f = fields[:, :, ::-1, :].copy()
    f[1] *= -1.0
    return sdf[:, ::-1, :].copy(), f, fluid[:, ::-1, :].copy()
