"""Dataset splits grouped by geometry, so no building layout is seen in training and evaluation.

Besides train / val / test (whole geometries drawn at random), a ``heldout`` split takes
whole *families* of geometries (e.g. every courtyard layout) and chosen geometries (e.g. the
map tiles of one district) out of the data before the others are drawn: the test of
generalisation to shapes of a kind the model never saw.
"""

from __future__ import annotations

import fnmatch
from collections import Counter
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from windplan.data.errors import DataError

SPLITS: tuple[str, ...] = ("train", "val", "test", "heldout")


def _target(size: float, total: int, name: str) -> int:
    """A split size as a number of samples: a fraction in [0, 1) of ``total``, or a count >= 1."""
    if isinstance(size, bool) or size < 0:
        raise DataError(f"split size {name}={size!r} must be a fraction in [0, 1) or a sample count >= 1")
    if size < 1:
        return round(float(size) * total)
    if float(size) != int(size):
        raise DataError(f"split size {name}={size!r} above 1 must be a whole number of samples")
    return int(size)


def heldout_geometries(geometry_ids: Sequence[str], families: Sequence[str], *, families_of: Sequence[str],
                       patterns: Sequence[str] = ()) -> set[str]:
    """The geometry ids that belong in the ``heldout`` split: those of a sample whose family is in
    ``families`` (``families_of[i]`` is sample ``i``'s), and those matching a glob in ``patterns``."""
    held = {g for g, f in zip(geometry_ids, families_of) if f in set(families)}
    held |= {g for g in geometry_ids if any(fnmatch.fnmatchcase(g, p) for p in patterns)}
    return held


def split_by_geometry(
    geometry_ids: Sequence[str], val: float = 0.1, test: float = 0.1, seed: int = 0,
    heldout: Collection[str] = (),
) -> dict[str, list[int]]:
    """Assign whole geometries to train / val / test / heldout; return the sample indices of each split.

    Parameters
    ----------
    geometry_ids
        The ``geometry_id`` of each sample.
    val, test
        Size of the validation and test splits: a fraction of the samples in [0, 1) or a
        number of samples (the paper's 256 and 64), counted among the samples that are not
        held out. Splits are filled with whole geometries in a seeded random order, test
        first, stopping at the count closest to the target; a non-zero target gets at least
        one geometry, and at least one stays for training. The rest is the training split.
    seed
        Seed of the geometry order; the same ids and seed always give the same split.
    heldout
        Geometry ids that go to the ``heldout`` split whatever the draw (see
        :func:`heldout_geometries`); ids not in ``geometry_ids`` are ignored.

    Raises
    ------
    DataError
        If the training split, or a split asked for with a non-zero size, ends up empty.
    """
    held = set(heldout)
    counts = Counter(g for g in geometry_ids if g not in held)
    order = sorted(counts)
    rng = np.random.default_rng(seed)
    order = [order[i] for i in rng.permutation(len(order))]
    total = sum(counts.values())
    assigned: dict[str, str] = {g: "heldout" for g in held}
    pos = 0
    for name, size in (("test", test), ("val", val)):
        want = _target(size, total, name)
        have = 0
        # The last geometry in the order always stays for training.
        while want > 0 and pos < len(order) - 1:
            n = counts[order[pos]]
            if have > 0 and abs(have + n - want) >= abs(have - want):
                break
            assigned[order[pos]] = name
            have += n
            pos += 1
        if want > 0 and have == 0:
            raise DataError(f"split {name!r} is empty: {len(order)} geometries (not held out) are not enough "
                            f"for train, val and test ({name}={size!r}); add geometries or set {name}=0")
    for gid in order[pos:]:
        assigned[gid] = "train"
    out: dict[str, list[int]] = {name: [] for name in SPLITS}
    for i, gid in enumerate(geometry_ids):
        out[assigned[gid]].append(i)
    if not out["train"]:
        raise DataError(f"split 'train' is empty: all {len(order)} geometries went to val/test "
                        f"(val={val!r}, test={test!r}); make val and test smaller")
    return out


def geometries_of(geometry_ids: Sequence[str], split: Mapping[str, Sequence[int]]) -> dict[str, set[str]]:
    """The set of geometry ids in each split (for leakage checks and logs)."""
    return {name: {geometry_ids[i] for i in idx} for name, idx in split.items()}
