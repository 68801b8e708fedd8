"""Time per simulated ping: the lake's echo synthesiser (the survey's simulated head).

The simulator must not be the survey's bottleneck; this used to be a timed
assertion in tests/test_sim.py, which failed on a loaded machine without
saying anything about the code.
"""

from __future__ import annotations

import time

import numpy as np

from nimscore.sim.echo import EchoSynth, Pose
from nimscore.sim.world import World


def test_lake_ping(benchmark) -> None:
    synth = EchoSynth(World.lake(seed=0), seed=0)
    xs = np.random.default_rng(0).uniform(0, 70, 50)

    times: list[float] = []

    def run() -> None:
        t = time.perf_counter()
        for x in xs:
            synth.ping(Pose(float(x), 0, 0.06), train_deg=0, range_m=10, sway_deg=2.0)
        times.append(time.perf_counter() - t)

    benchmark(run)
    benchmark.extra_info["ms_per_ping_best"] = min(times) / len(xs) * 1e3
