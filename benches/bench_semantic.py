"""Throughput of nimscore.semantic.echo_features on 100 000 real 500-sample pings."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nimscore.io import read_852
from nimscore.semantic import echo_features

CIDCO = (
    Path(__file__).resolve().parents[1]
    / "tests"
    / "data"
    / "real"
    / "cidco-2016-11-18-echosounder.852"
)
N_PINGS = 100_000


def test_echo_features_throughput(benchmark) -> None:
    echoes = np.asarray(read_852(CIDCO).echoes)
    pings = np.ascontiguousarray(np.tile(echoes, (N_PINGS // len(echoes) + 1, 1))[:N_PINGS])
    times: list[float] = []

    def run() -> dict[str, np.ndarray]:
        t = time.perf_counter()
        out = echo_features(pings, 10.0)
        times.append(time.perf_counter() - t)
        return out

    out = benchmark(run)
    assert len(out["peak"]) == N_PINGS
    benchmark.extra_info["pings_per_s"] = N_PINGS / min(times)
