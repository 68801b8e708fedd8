"""Many small simulated ``.852`` files, for the archive tests and benchmark.

Test code (``docs/architecture.md``: test-only generators live under ``tests/``). The
echoes come from the simulator (:class:`nimscore.sim.EchoSynth` in the simulated
lake, seen from a few depths and angles), the files from :class:`Writer852`, as
``nimscore sonar record`` writes them. Synthesising a ping costs milliseconds, so
each setting has a small pool of pings and every file draws its own sequence from
it (plus its own time, gain and head): the files all differ, byte for byte.

:func:`write_sim_files` writes ``n`` such files; :func:`corrupt` and
:func:`truncated` make the two kinds of bad file an archive run must list.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from nimscore.devices.sonar852 import encode_reply
from nimscore.devices.sonar852.codec import (
    STATUS_ECHO_SOUNDER,
    STATUS_SCANNING_HEAD,
    head_angle_to_position,
)
from nimscore.io import Writer852
from nimscore.sim import EchoSynth, Pose, World

#: (samples per ping, range setting m, head ID) of the pools; 0x11 is an echo
#: sounder (head position fixed at 1400), 0x10 a scanning head.
SETTINGS = ((500, 10, 0x11), (500, 5, 0x11), (252, 10, 0x10))
POOL = 24


def _pools(seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per setting: echoes (POOL, n), profile ranges in cm, head angles."""
    synth = EchoSynth(World.lake(seed=seed), seed=seed)
    out = []
    for n, range_m, head in SETTINGS:
        echoes = np.empty((POOL, n), np.uint8)
        profile = np.empty(POOL, np.int64)
        angles = np.zeros(POOL)
        for i in range(POOL):
            angle = 0.0 if head == 0x11 else float(3 * (i % 7) - 9)
            ping = synth.ping(
                Pose(35.0 + 0.5 * i, 0.0, 0.3), train_deg=angle, range_m=range_m, n_samples=n
            )
            echoes[i] = ping.echo
            r = ping.true_range_m
            profile[i] = 0 if not np.isfinite(r) else min(round(r * 100), 16383)
            angles[i] = angle
        out.append((echoes, profile, angles))
    return out


def write_sim_files(
    folder: Path, n: int, *, pings: tuple[int, int] = (20, 50), seed: int = 0
) -> list[Path]:
    """Write ``n`` simulated files ``sim-0000.852``... into `folder`; return their paths.

    File ``k`` has between ``pings[0]`` and ``pings[1]`` pings of setting
    ``k % len(SETTINGS)``, one per second from its own start time; every fifth file
    records a sound speed of 1460 m/s in its headers.
    """
    folder.mkdir(parents=True, exist_ok=True)
    pools = _pools(seed)
    rng = np.random.default_rng(seed)
    start = dt.datetime(2024, 5, 1, 8, 0, 0)
    paths = []
    for k in range(n):
        which = k % len(SETTINGS)
        _, range_m, head = SETTINGS[which]
        echoes, profile, angles = pools[which]
        count = int(rng.integers(pings[0], pings[1] + 1))
        picks = rng.integers(0, POOL, count)
        settings: dict[str, object] = {"start_gain_db": int(rng.integers(0, 20))}
        if k % 5 == 0:
            settings["sound_velocity_m_s"] = 1460.0
        t0 = start + dt.timedelta(hours=k)
        path = folder / f"sim-{k:04d}.852"
        with Writer852(path, append=False, fsync_every=0) as w:
            for j, p in enumerate(picks.tolist()):
                frame = encode_reply(
                    echoes[p],
                    head_id=head,
                    status=STATUS_ECHO_SOUNDER if head == 0x11 else STATUS_SCANNING_HEAD,
                    head_position=1400 if head == 0x11 else head_angle_to_position(angles[p]),
                    range_m=range_m,
                    profile_range_cm=int(profile[p]),
                )
                w.write(frame, timestamp=t0 + dt.timedelta(seconds=j), settings=settings)
        paths.append(path)
    return paths


def corrupt(source: Path, out: Path, shot: int = 5) -> Path:
    """`source` with the magic ``852`` of shot `shot` overwritten (a FormatError)."""
    data = bytearray(source.read_bytes())
    size = int.from_bytes(data[4:6], "big")
    data[shot * size : shot * size + 3] = b"XYZ"
    out.write_bytes(bytes(data))
    return out


def truncated(source: Path, out: Path) -> Path:
    """`source` cut in the middle of its third shot (a TruncatedFileError)."""
    data = source.read_bytes()
    size = int.from_bytes(data[4:6], "big")
    out.write_bytes(data[: 2 * size + size // 2])
    return out
