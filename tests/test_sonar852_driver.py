"""The Imagenex 852 driver against the simulated head, over a real pty and TCP."""

from __future__ import annotations

import time

import numpy as np
import pytest

from nimscore.devices.sonar852 import HeadPositionError, Sonar852, SonarSettings
from nimscore.errors import DeviceError, DeviceTimeout
from nimscore.sim.sonar852 import SimulatedSonar852


def ramp(settings, angle):
    """A cheap deterministic echo that encodes the angle, for checking replies."""
    e = np.full(settings.data_points, 2, np.uint8)
    e[: int(abs(angle)) % 100 + 1] = 40
    return e, int(abs(angle) * 10)


def test_thousand_pings_over_a_pty_lose_nothing():
    with SimulatedSonar852(echo_source=ramp, timing=0) as sim, Sonar852(sim.url) as sonar:
        angles = [3 * ((i % 121) - 60) for i in range(1000)]
        replies = [sonar.ping(a) for a in angles]
        assert len(replies) == 1000
        assert [r.head_angle_deg for r in replies] == [float(a) for a in angles]
        assert all(r.profile_range_cm == abs(a) * 10 for r, a in zip(replies, angles, strict=True))
        assert sonar.stats.pings == 1000 and sonar.stats.retries == 0
        assert sonar.parser.bad_frames == 0 and sonar.parser.dropped_bytes == 0
        assert sim.stats.replies == 1000 and sim.stats.bad_commands == 0


def test_tcp_and_both_sample_counts():
    with SimulatedSonar852("tcp", echo_source=ramp, timing=0) as sim:
        assert sim.url.startswith("socket://127.0.0.1:")
        with Sonar852(sim.url) as sonar:
            assert sonar.ping(0).kind == "IGX"
            r = sonar.ping(90, SonarSettings(data_points=252, range_m=30))
            assert (r.kind, len(r.echo), r.range_m, r.head_angle_deg) == ("IMX", 252, 30, 90.0)


def test_sector_scan_and_wrapped_train_angles():
    with SimulatedSonar852(echo_source=ramp, timing=0) as sim, Sonar852(sim.url) as sonar:
        scan = sonar.sector_scan(-90, 90, 6)
        assert [r.head_angle_deg for r in scan] == [float(a) for a in range(-90, 91, 6)]
        # 210 deg is the same direction as -150: the seed's check accepts +-360.
        assert sonar.ping(210).head_angle_deg == -150.0


def test_garbage_on_the_line_is_skipped_and_counted():
    with (
        SimulatedSonar852(echo_source=ramp, timing=0, garbage_every=3, seed=7) as sim,
        Sonar852(sim.url) as sonar,
    ):
        for i in range(60):
            assert sonar.ping(3 * (i % 30)).head_angle_deg == 3 * (i % 30)
        assert sim.stats.garbage_bytes > 0
        assert sonar.parser.dropped_bytes == sim.stats.garbage_bytes
        assert sonar.stats.pings == 60


def test_head_that_stops_mid_frame_times_out_within_the_deadline():
    with (
        SimulatedSonar852(echo_source=ramp, timing=0, stop_after=5) as sim,
        Sonar852(sim.url, timeout=0.2, retries=1) as sonar,
    ):
        for _ in range(5):
            sonar.ping(0)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout) as info:
            sonar.ping(0)
        elapsed = time.monotonic() - t0
        assert 0.4 <= elapsed < 0.4 + 0.25, elapsed
        assert "pending" in str(info.value)
        assert isinstance(info.value, TimeoutError)
        assert sonar.stats.timeouts == 2


def test_position_mismatch_is_retried_then_raised():
    # An echo sounder always answers from 1400 (0 deg); asking a scanning-head check of it fails.
    with (
        SimulatedSonar852(echo_source=ramp, timing=0, head_id=0x11) as sim,
        Sonar852(sim.url, retries=2, check_position=True) as sonar,
    ):
        assert sonar.ping(0).head_angle_deg == 0.0
        with pytest.raises(HeadPositionError):
            sonar.ping(90)
        assert sonar.stats.position_mismatches == 3


def test_vanished_port_raises_device_error():
    sim = SimulatedSonar852(echo_source=ramp, timing=0).start()
    sonar = Sonar852(sim.url, timeout=0.3, retries=0)
    sonar.ping(0)
    sim.stop()
    with pytest.raises(DeviceError):
        sonar.ping(0)
    sonar.close()


def test_loopback_and_missing_ports():
    with Sonar852("loop://", timeout=0.1, retries=0) as sonar:
        with pytest.raises(DeviceTimeout):
            sonar.ping(0)  # the command comes back, but never a reply
    with pytest.raises(DeviceError):
        Sonar852("/dev/does-not-exist-852")


def test_realistic_timing():
    # 10 m two-way travel + 513 bytes at 115200 baud = 13 + 45 ms per ping.
    with SimulatedSonar852(echo_source=ramp, timing=1.0) as sim, Sonar852(sim.url) as sonar:
        t0 = time.monotonic()
        for _ in range(5):
            sonar.ping(0)
        per_ping = (time.monotonic() - t0) / 5
        assert 0.055 < per_ping < 0.2
