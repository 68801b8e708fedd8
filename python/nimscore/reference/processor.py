"""The reference ``EchoProcessor``: the same API as :class:`nimscore.EchoProcessor`,
in plain NumPy, built from :mod:`.seed` and :mod:`.robust`."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from .cluster import cluster_1d
from .robust import RobustParams, robust_batch, robust_process
from .seed import SeedParams, seed_get_range, seed_process

__all__ = ["EchoProcessor", "robust_estimate"]


def robust_estimate(
    index: np.ndarray, confidence: np.ndarray, level: float
) -> tuple[float, float, int]:
    """Cluster the found leading edges; the cluster with most total confidence wins.

    Returns ``(median index, total confidence / pings, support)``, or
    ``(nan, 0, 0)`` when no ping found anything. Ties go to the nearer cluster.
    """
    index = np.asarray(index)
    confidence = np.asarray(confidence, dtype=np.float64)
    found = index >= 0
    if not np.any(found):
        return math.nan, 0.0, 0
    values = index[found].astype(np.float64)
    conf = confidence[found]
    order = np.argsort(values, kind="stable")
    values, conf = values[order], conf[order]
    labels = cluster_1d(values, level)
    best, best_score = 1, -math.inf
    for lab in range(1, int(labels.max()) + 1):
        score = 0.0
        for c in conf[labels == lab]:
            score += float(c)
        if score > best_score:
            best, best_score = lab, score
    members = values[labels == best]
    return float(np.median(members)), min(max(best_score / len(index), 0.0), 1.0), len(members)


class EchoProcessor:
    """Plain-NumPy twin of :class:`nimscore.EchoProcessor` (same parameters)."""

    def __init__(
        self, range_m: float, n_samples: int = 500, mode: str = "robust", **params: Any
    ) -> None:
        self.range_m = float(range_m)
        self.n_samples = int(n_samples)
        self.mode = mode
        per_m = self.n_samples / self.range_m
        params = {k: v for k, v in params.items() if v is not None}
        if "expected_m" in params:
            params["expected"] = params.pop("expected_m") * per_m
        if "er_window_m" in params:
            params["er_window"] = params.pop("er_window_m") * per_m
        if mode == "seed":
            self.seed = replace(SeedParams(), **params)
        else:
            self.robust = replace(RobustParams(), **params)

    def _metres(self, index: float) -> float:
        return index * self.range_m / self.n_samples if index >= 0 else math.nan

    def process(
        self, echo: Any, expected_m: float | None = None, gain_db: float | None = None
    ) -> tuple[float, int, float, np.ndarray]:
        """``(range_m, index, confidence, maxima)`` of one echo."""
        echo = np.asarray(echo, dtype=np.float64)
        if self.mode == "seed":
            maxima, _ = seed_process(echo, self.seed)
            index = int(maxima[0]) if len(maxima) else -1
            conf = 1.0 / len(maxima) if len(maxima) else 0.0
            return self._metres(index), index, conf, maxima
        p = self.robust
        if expected_m is not None:
            p = replace(p, expected=expected_m * self.n_samples / self.range_m)
        r = robust_process(echo, p, gain_db)
        return self._metres(r.index), r.index, r.confidence, r.maxima

    def process_batch(
        self, echoes: Any, expected_m: Any = None, gain_db: Any = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(range_m, index, confidence, maxima, offsets)`` of every row.

        ``expected_m``: one value for all rows or one per row (NaN: none);
        ``gain_db``: one start gain for all rows or one per row (robust mode).
        """
        echoes = np.asarray(echoes)
        per_row = np.broadcast_to(
            np.nan if expected_m is None else np.asarray(expected_m, np.float64), len(echoes)
        )
        if self.mode == "seed":
            rows = [
                self.process(e, None if math.isnan(x) else float(x))
                for e, x in zip(echoes, per_row, strict=True)
            ]
        else:  # with the bed tracked over the rows
            gains = (
                None
                if gain_db is None
                else np.broadcast_to(np.asarray(gain_db, float), len(echoes))
            )
            pings = robust_batch(
                echoes.astype(np.float64),
                self.range_m / self.n_samples,
                self.robust,
                per_row * self.n_samples / self.range_m,
                gains,
            )
            rows = [(self._metres(r.index), r.index, r.confidence, r.maxima) for r in pings]
        maxima = [r[3] for r in rows]
        offsets = np.concatenate([[0], np.cumsum([len(m) for m in maxima])]).astype(np.int64)
        flat = np.concatenate(maxima).astype(np.int64) if rows else np.zeros(0, np.int64)
        return (
            np.array([r[0] for r in rows], dtype=np.float64),
            np.array([r[1] for r in rows], dtype=np.int64),
            np.array([r[2] for r in rows], dtype=np.float64),
            flat,
            offsets,
        )

    def estimate(self, pings: Any, expected_m: Any = None) -> tuple[float, float, int]:
        """``(range_m, confidence, support)`` over several pings."""
        _rng, index, conf, maxima, offsets = self.process_batch(pings, expected_m)
        if self.mode == "seed":
            per_ping = [maxima[offsets[i] : offsets[i + 1]] for i in range(len(index))]
            idx, support = seed_get_range(per_ping, self.seed)
            conf_total = min(support / len(index), 1.0) if len(index) else 0.0
            return self._metres(idx) if not math.isnan(idx) else math.nan, conf_total, support
        idx, c, support = robust_estimate(index, conf, self.robust.cluster_level)
        return (self._metres(idx) if not math.isnan(idx) else math.nan), c, support
