"""Time averages with their sampling error: batch means, start-up detection, convergence targets.

The mean of a correlated time series carries a sampling error that the series itself can
estimate. :class:`BatchMeans` keeps the flow's samples as consecutive batches (the running sums
of u and u.u of each, from the engine's accumulators):

Sampling error (batch means / blocking, Flyvbjerg & Petersen 1989)
    Batches longer than the integral time are nearly independent, so the standard error of the
    mean over ``n`` batches is their scatter / sqrt(n). When the number of batches reaches
    ``2 * batches`` adjacent pairs merge (the batch doubles), so an error always rests on
    ``batches`` to ``2 * batches`` batches whose length grows with the run, the plateau region
    of a blocking analysis. The error of ``k = (<u.u> - <u>.<u>) / 2`` follows by the delta
    method: each batch's deviation ``(d<u.u>_b - 2 <u>.d<u>_b) / 2``.

Start-up (MSER, White 1997; the marginal standard error rule)
    A run starts from a guessed field, so its first batches are not samples of the steady
    flow. For each of two spatial means per batch over the fluid (the streamwise velocity and
    the batch's own resolved TKE, which keeps growing while wakes develop), MSER picks the
    truncation ``d <= n/2`` minimising ``var(x[d:]) / (n - d)``; the flow counts as statistically
    steady once the larger of the two lies inside the first half of the series (not on its
    boundary), and batches before it are dropped. Both statistics are detected from the run, not assumed.

Relative errors (per channel u, v, w, k) are ``||se|| / ||mean||`` over the fluid cells, the
same normalised L2 that the surrogate's error uses, so they say how far the sample's target
is from the infinitely long average in the surrogate's own metric (its noise floor).
Everything here works in lattice units on the model grid; the solver converts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from windplan.conventions import FIELD_CHANNELS

#: Fewest batches a start-up decision looks at.
MIN_DECISION_BATCHES: int = 8


def mser_truncation(series: np.ndarray) -> int:
    """The MSER truncation point of a 1-D ``series``: ``argmin_d var(x[d:]) / (n - d)`` over ``d <= n / 2``.

    The search stops at half the series: near its end the statistic rests on a handful of
    points and can be small by chance (MSER's known end effect); a minimum at ``n // 2`` means
    the start-up may not be over yet.
    """
    x = np.asarray(series, dtype=float)
    n = x.size
    best, best_d = math.inf, 0
    for d in range(n // 2 + 1):
        tail = x[d:]
        score = tail.var() / tail.size
        if score < best:
            best, best_d = score, d
    return best_d


@dataclass
class BatchStatistics:
    """Mean flow of the kept batches and its sampling error (lattice units, model grid).

    ``mean`` is ``(3, nx, ny, nz)``, ``tke`` ``(nx, ny, nz)``, ``stderr`` ``(4, nx, ny, nz)``
    (standard errors of u, v, w and k); ``relative_error`` maps channel -> ``||se|| / ||mean||``
    over the fluid cells.
    """

    mean: np.ndarray
    tke: np.ndarray
    stderr: np.ndarray
    relative_error: dict[str, float]
    batches: int
    samples: int


@dataclass
class BatchMeans:
    """Consecutive batch means of the sampled flow (see the module doc).

    Parameters
    ----------
    fluid
        Boolean ``(nx, ny, nz)``: the cells whose statistics count.
    batches
        ``B``: errors rest on ``B`` to ``2 B`` batches (pairs merge at ``2 B``).
    """

    fluid: np.ndarray
    batches: int = 16
    _u: list[np.ndarray] = field(default_factory=list)    # (3, nx, ny, nz) float32 batch means
    _uu: list[np.ndarray] = field(default_factory=list)   # (nx, ny, nz) float32
    counts: list[int] = field(default_factory=list)       # samples per batch
    ends: list[int] = field(default_factory=list)         # step of each batch's last sample
    starts: list[int] = field(default_factory=list)       # step after which each batch began
    _total_u: np.ndarray | None = None                    # fp64 sums over the kept batches
    _total_uu: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.counts)

    @property
    def samples(self) -> int:
        return int(sum(self.counts))

    @property
    def first_step(self) -> int:
        """The step after which the kept batches begin (0 when there are none)."""
        return self.starts[0] if self.starts else 0

    def add(self, sum_u: np.ndarray, sum_uu: np.ndarray, count: int, start: int, end: int) -> None:
        """Close a batch from the engine's running sums ``(3, ...)`` and ``(...)`` of ``count`` samples."""
        if count < 1:
            return
        if self._total_u is None:
            self._total_u = np.zeros_like(sum_u, dtype=np.float64)
            self._total_uu = np.zeros_like(sum_uu, dtype=np.float64)
        self._total_u += sum_u
        self._total_uu += sum_uu
        self._u.append((sum_u / count).astype(np.float32))
        self._uu.append((sum_uu / count).astype(np.float32))
        self.counts.append(int(count))
        self.starts.append(int(start))
        self.ends.append(int(end))
        if len(self.counts) >= 2 * self.batches:
            self._merge_pairs()

    def _merge_pairs(self) -> None:
        u, uu, counts, starts, ends = [], [], [], [], []
        for i in range(0, len(self.counts) - 1, 2):
            a, b = self.counts[i], self.counts[i + 1]
            w = a + b
            u.append(((a * self._u[i].astype(np.float64) + b * self._u[i + 1]) / w).astype(np.float32))
            uu.append(((a * self._uu[i].astype(np.float64) + b * self._uu[i + 1]) / w).astype(np.float32))
            counts.append(w)
            starts.append(self.starts[i])
            ends.append(self.ends[i + 1])
        if len(self.counts) % 2:
            u.append(self._u[-1]), uu.append(self._uu[-1]), counts.append(self.counts[-1])
            starts.append(self.starts[-1]), ends.append(self.ends[-1])
        self._u, self._uu, self.counts, self.starts, self.ends = u, uu, counts, starts, ends

    def drop_first(self, n: int) -> None:
        """Forget the first ``n`` batches (the start-up)."""
        for i in range(n):
            self._total_u -= self.counts[i] * self._u[i].astype(np.float64)
            self._total_uu -= self.counts[i] * self._uu[i].astype(np.float64)
        del self._u[:n], self._uu[:n], self.counts[:n], self.starts[:n], self.ends[:n]

    def observables(self) -> np.ndarray:
        """``(2, n)``: per batch the fluid-mean streamwise velocity and the fluid-mean of the batch's own TKE."""
        f = self.fluid
        out = np.empty((2, len(self)))
        for b, (u, uu) in enumerate(zip(self._u, self._uu)):
            um = u[:, f].astype(np.float64)
            out[0, b] = um[0].mean()
            out[1, b] = 0.5 * (uu[f] - (um * um).sum(axis=0)).mean()
        return out

    def startup_batches(self) -> int | None:
        """Batches to drop as start-up (MSER on :meth:`observables`), or None while the flow is not steady yet."""
        n = len(self)
        if n < MIN_DECISION_BATCHES:
            return None
        d = max(mser_truncation(x) for x in self.observables())
        return d if d < n // 2 else None

    def statistics(self) -> BatchStatistics:
        """Mean, TKE and their standard errors over the kept batches (:class:`BatchStatistics`)."""
        if not self.counts:
            raise ValueError("no batches have been closed")
        counts = np.asarray(self.counts, dtype=np.float64)
        total = counts.sum()
        mean = self._total_u / total
        mean_uu = self._total_uu / total
        tke = 0.5 * np.maximum(mean_uu - (mean * mean).sum(axis=0), 0.0)
        n = len(counts)
        var_u = np.zeros_like(mean)
        var_k = np.zeros_like(tke)
        if n > 1:
            weights = (counts / total) ** 2 * n / (n - 1)
            for w, u, uu in zip(weights, self._u, self._uu):
                du = u - mean
                var_u += w * du * du
                dk = 0.5 * (uu - mean_uu) - (mean * du).sum(axis=0)
                var_k += w * dk * dk
        stderr = np.concatenate([np.sqrt(var_u), np.sqrt(var_k)[None]])
        if n < 2:
            stderr[:] = np.inf
        return BatchStatistics(mean, tke, stderr, relative_errors(np.concatenate([mean, tke[None]]), stderr, self.fluid),
                               n, int(total))


def relative_errors(fields: np.ndarray, stderr: np.ndarray, fluid: np.ndarray) -> dict[str, float]:
    """Channel -> ``||stderr|| / ||field||`` over ``fluid`` cells (``(4, ...)`` arrays; 0 / 0 is 0, x / 0 inf)."""
    out = {}
    for name, f, s in zip(FIELD_CHANNELS, fields, stderr):
        num = float(np.sqrt(np.sum(np.asarray(s[fluid], np.float64) ** 2)))
        den = float(np.sqrt(np.sum(np.asarray(f[fluid], np.float64) ** 2)))
        out[name] = 0.0 if num == 0.0 else (num / den if den > 0.0 else math.inf)
    return out
