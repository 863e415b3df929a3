"""An in-memory cache of decompressed model-frame samples, and the memory it needs.

Reading a sample from a shard means decompressing its gzip chunks and turning it into the
model frame (a rotation and a signed-distance transform when the wind is not from 270).
The training split is read every epoch, so the data module can keep it decompressed in
memory instead (:class:`SampleCache`); it first checks that the cache fits.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence

import numpy as np

from windplan.data.errors import DataError
from windplan.data.frames import ModelFrameSample

log = logging.getLogger(__name__)

#: What ``cache`` of :class:`~windplan.data.datamodule.ShardDataModule` accepts.
CACHE_MODES: tuple[str, ...] = ("auto", "memory", "none")
#: ``auto`` caches only if the cache takes at most this share of the memory available now
#: (the machine is shared; training itself needs memory too).
AUTO_SHARE = 0.5


def sample_bytes(grid: Sequence[int], stderr: bool) -> int:
    """Bytes of one cached :class:`~windplan.data.frames.ModelFrameSample` on ``grid``: float32 sdf and fields, bool fluid,
    float32 standard errors if ``stderr``."""
    cells = int(np.prod([int(n) for n in grid]))
    return cells * (4 + 4 * 4 + 1 + (4 * 4 if stderr else 0))


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation now (``MemAvailable`` of ``/proc/meminfo``, else the
    free physical pages), or None where neither can be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def gib(n: float) -> str:
    """``n`` bytes for a message: GiB with two decimals, or MiB with one below 1 GiB."""
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def decide_cache(mode: str, need: int, what: str, available: int | None = None) -> bool:
    """Whether to cache ``need`` bytes of ``what`` (e.g. "the train and val splits, 560 samples").

    ``none``: never. ``memory``: always, and a :class:`DataError` of one line with both sizes if it
    does not fit in the memory available now. ``auto``: if it takes at most :data:`AUTO_SHARE` of
    that memory; otherwise stream from the shards and say so in one log line.
    """
    if mode not in CACHE_MODES:
        raise DataError(f"unknown cache mode {mode!r}; choose one of {CACHE_MODES}")
    if mode == "none":
        return False
    free = available_memory() if available is None else available
    if mode == "memory":
        if free is not None and need > free:
            raise DataError(f"the in-memory cache of {what} needs {gib(need)} but only {gib(free)} of memory is "
                            f"available: stream from the shards instead (cache=none, or auto)")
        return True
    if free is not None and need > AUTO_SHARE * free:
        log.info("not caching %s: it needs %s, more than %.0f %% of the %s available; streaming from the shards",
                 what, gib(need), 100 * AUTO_SHARE, gib(free))
        return False
    return True


class SampleCache:
    """Decompressed samples by index, filled once (in the main process, before any loader worker forks, so
    the workers share its pages)."""

    def __init__(self) -> None:
        self._items: dict[int, ModelFrameSample] = {}

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, index: int) -> bool:
        return index in self._items

    def get(self, index: int) -> ModelFrameSample:
        return self._items[index]

    def put(self, index: int, sample: ModelFrameSample) -> None:
        self._items[index] = sample

    @property
    def nbytes(self) -> int:
        return sum(s.nbytes for s in self._items.values())
