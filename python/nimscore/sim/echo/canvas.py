"""One ping's intensities on its sample grid: exact pulses and FFT-smeared returns.

Examples
--------
>>> import numpy as np
>>> c = Canvas(8, 1.0, 1.0)
>>> c.pulses(np.array([2.0]), 4.0, 0.0)
>>> coh, inc = c.render(KernelCache())
>>> coh.tolist()
[0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0]
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["Canvas", "KernelCache", "exp_key"]


class Canvas:
    """Accumulates one ping's intensities on its sample grid.

    Pulses are added exactly (bin-averaged boxes); smeared returns are
    deposited as energy and convolved with their kernels in one batched FFT.
    """

    def __init__(self, n: int, h: float, pulse_m: float) -> None:
        self.n, self.h, self.w = n, h, pulse_m
        self.nfft = 1 << (2 * n + 4 - 1).bit_length()
        self.lo = (np.arange(n) - 0.5) * h
        self.hi = self.lo + h
        self.starts: list[np.ndarray] = []
        self.coh: list[np.ndarray] = []
        self.inc: list[np.ndarray] = []
        self.keys: dict[tuple[str, float], int] = {}
        self.dep_group: list[np.ndarray] = []
        self.dep_at: list[np.ndarray] = []
        self.dep_value: list[np.ndarray] = []

    def pulses(self, start: np.ndarray, coherent: Any, incoherent: Any) -> None:
        """Boxes ``[start, start + pulse]`` of peak intensities ``coherent`` / ``incoherent``."""
        start = np.atleast_1d(start)
        zeros = np.zeros(start.shape)
        self.starts.append(start)
        self.coh.append(zeros + coherent)
        self.inc.append(zeros + incoherent)

    def deposit(self, key: tuple[str, float], at: np.ndarray, value: Any) -> None:
        """Add ``value`` at ranges ``at`` (split linearly between samples) to kernel ``key``."""
        at = np.atleast_1d(at)
        group = self.keys.setdefault(key, len(self.keys))
        self.dep_group.append(np.full(at.shape, group))
        self.dep_at.append(at)
        self.dep_value.append(np.zeros(at.shape) + value)

    def render(self, kernels: KernelCache) -> tuple[np.ndarray, np.ndarray]:
        """Coherent and incoherent intensity per sample."""
        n = self.n
        coh = np.zeros(n)
        inc = np.zeros(n)
        if self.starts:
            s = np.concatenate(self.starts)
            levels = np.stack([np.concatenate(self.coh), np.concatenate(self.inc)])
            ov = np.minimum(self.hi[None, :], s[:, None] + self.w) - np.maximum(
                self.lo[None, :], s[:, None]
            )
            np.maximum(ov, 0.0, out=ov)
            both = levels @ ov / self.h
            coh += both[0]
            inc += both[1]
        if self.keys:
            p = np.concatenate(self.dep_at) / self.h
            value = np.concatenate(self.dep_value)
            group = np.concatenate(self.dep_group)
            keep = (p >= 0) & (p < n + 2) & (value > 0)
            p, value, group = p[keep], value[keep], group[keep]
            i0 = np.floor(p).astype(np.int64)
            frac = p - i0
            width = n + 4
            cells = np.concatenate([group * width + i0, group * width + i0 + 1])
            weights = np.concatenate([value * (1 - frac), value * frac])
            grids = np.zeros((len(self.keys), self.nfft))
            grids[:, :width] = np.bincount(
                cells, weights=weights, minlength=len(self.keys) * width
            ).reshape(len(self.keys), width)
            spec = np.fft.rfft(grids, axis=1)
            ker = np.stack([kernels.get(key, self.nfft, n) for key in self.keys])
            out = np.fft.irfft(spec * ker, n=self.nfft, axis=1)[:, :n]
            inc += np.maximum(out.sum(axis=0), 0.0)
        return coh, inc


class KernelCache:
    """FFTs of the smearing kernels, by ``(kind, length in samples)``."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, float, int, int], np.ndarray] = {}

    def get(self, key: tuple[str, float], nfft: int, n: int) -> np.ndarray:
        kind, length = key
        full = (kind, length, nfft, n)
        hit = self._cache.get(full)
        if hit is not None:
            return hit
        k = np.zeros(nfft)
        if kind == "exp":
            # unit-sum exponential: bin-averaged e^(-m / length) for m >= 0
            m: np.ndarray = np.arange(n + 1, dtype=np.float64)  # float here, int for "ramp"
            lam = max(length, 1e-3)
            k[: n + 1] = np.exp(-np.maximum(m - 0.5, 0) / lam) - np.exp(-(m + 0.5) / lam)
            k[: n + 1] /= k[: n + 1].sum()
        elif kind == "ramp":
            # peak-one rising ramp over the `length` samples before the deposit
            t = max(length, 1.0)
            m = np.arange(0, min(math.ceil(t), n - 1) + 1)
            vals = ((t - m) / t) ** 2
            k[0] = vals[0]
            k[nfft - m[1:]] = vals[1:]
        else:  # pragma: no cover - internal misuse
            raise ValueError(kind)
        spec = np.fft.rfft(k)
        if len(self._cache) > 512:
            self._cache.clear()
        self._cache[full] = spec
        return spec


def exp_key(length_samples: float) -> tuple[str, float]:
    """Cache key of an exponential kernel, rounded finer for short kernels."""
    if length_samples < 5:
        return ("exp", round(length_samples, 2))
    if length_samples < 20:
        return ("exp", round(length_samples, 1))
    return ("exp", float(round(length_samples)))
