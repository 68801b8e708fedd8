"""Time per simulated ping: the lake's echo synthesiser (the survey's simulated head).

The simulator must not be the survey's bottleneck; this used to be a timed
assertion in tests/test_sim.py, which failed on a loaded machine without
saying anything about the code. No baseline; 1 thread.

Run for numbers:   python -m pytest benches/bench_sim.py --benchmark-enable -s -p no:cacheprovider

The pings are checked against the world they simulate: the echo core
(``nimscore.EchoProcessor``) finds the bed within 0.1 m of the lake's depth
below the transducer in at least 80% of them (measured: 46 of 50; the rest are
echoes off something above the bed).
"""

from __future__ import annotations

import time

import numpy as np

import nimscore
from nimscore.sim.echo import EchoSynth, Pose, SimPing
from nimscore.sim.world import World

from . import record


def test_lake_ping(benchmark) -> None:
    world = World.lake(seed=0)
    synth = EchoSynth(world, seed=0)
    xs = np.random.default_rng(0).uniform(0, 70, 50)
    z = 0.06

    times: list[float] = []

    def run() -> list[SimPing]:
        t = time.perf_counter()
        out = [synth.ping(Pose(float(x), 0, z), train_deg=0, range_m=10, sway_deg=2.0) for x in xs]
        times.append(time.perf_counter() - t)
        return out

    pings = benchmark(run)
    record(benchmark, "sim", "sim", "nimscore.sim EchoSynth.ping (NumPy)", 1)
    benchmark.extra_info["ms_per_ping_best"] = min(times) / len(xs) * 1e3
    assert len(pings) == len(xs) and all(p.echo.shape == (500,) for p in pings)
    found = nimscore.EchoProcessor(10.0).process_batch(np.stack([p.echo for p in pings]), threads=1)
    error_m = np.abs(found.range_m - (np.asarray(world.depth(xs)) - z))
    benchmark.extra_info["pings_bed_within_0.1_m"] = int(np.sum(error_m < 0.1))
    assert np.sum(error_m < 0.1) >= 0.8 * len(xs)
