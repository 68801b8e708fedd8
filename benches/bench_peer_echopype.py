"""Peer benchmark: echopype's ``detect_seafloor(method="basic")`` beside nimscore robust.

Both run on every ping of both vendored recordings (tests/data/real/*.852)
and are scored against the device's own range (the echo sounder's bottom,
the scanning head's profile range; NaN, from a device range of 0, is "the
device reports none"):

* agreement: share of the pings with a device range where the method's range
  is within max(10 cm, 2 samples) of it;
* false bottoms: share of the pings without one where the method reports one.

echopype's parameters were FIXED before scoring, as a user without the
device's answer would choose them, and are not tuned on these numbers:

* Sv proxy: ``20 log10(counts)`` (the 852 records uncalibrated 8-bit
  amplitudes, full scale 127 counts in both recordings; echopype's detector
  wants Sv in dB, and its default threshold of -50 dB assumes calibrated Sv,
  so on the proxy it finds nothing);
* ``threshold``: 6 dB below full scale, ``20 log10(127) - 6`` (a bed return
  of a hard bottom in reach reaches within a few dB of saturation at the
  gains used; a single value gives echopype's window [t, t + 10 dB], which
  includes full scale);
* ``bin_skip_from_surface``: 0.5 m in bins (past the transmit ring-down of
  the echo sounder, about 0.3-0.6 m here);
* ``offset_m``: 0 (the device's range is the echo's onset, not above it).

When no bin passes the threshold echopype's ``argmax`` returns the first
searched bin; that is counted as "no bottom" here (the fair reading), using
the same threshold window. blackwell is not run: it needs split-beam angles
the 852 does not record.

echopype (>= Python 3.11) comes with the ``compare`` extra and with
``test``; run as ``python -m pytest benches/bench_peer_echopype.py -s``: the
scores are printed and checked only for sanity (the requirements on nimscore
are in tests/test_no_bottom.py). The numbers are in docs/no-bottom.md.
"""

from __future__ import annotations

import logging
import sys
import warnings

import numpy as np
import pytest
from tests.conftest import ECHOSOUNDER, SCANNING

import nimscore
from nimscore.io import read_852

if sys.version_info < (3, 11):  # echopype 0.11 needs Python >= 3.11
    pytest.skip("echopype needs Python >= 3.11", allow_module_level=True)

_LOG_DISABLED = logging.root.manager.disable
try:
    import echopype.mask
    import xarray as xr
except ImportError as exc:  # a failure, not a skip: the [test] extra brings echopype
    pytest.fail(
        f"the peer benchmark needs echopype ({exc}): pip install -e '.[test]' (or '.[compare]')",
        pytrace=False,
    )
# importing echopype calls logging.disable(logging.WARNING) for the whole process: this
# module is imported when the suite is collected, which hid every INFO and WARNING record
# of every test after it from any handler but caplog's (a survey's progress lines)
logging.disable(_LOG_DISABLED)

FULL_SCALE_COUNTS = 127
THRESHOLD_DB = 20 * np.log10(FULL_SCALE_COUNTS) - 6.0
SKIP_M = 0.5
OFFSET_M = 0.0


def echopype_basic(rec) -> np.ndarray:
    """echopype's basic detector on the Sv proxy of ``rec``: range per ping (NaN: none)."""
    n = rec.n_samples
    res = float(rec.range_m[0]) / n
    with np.errstate(divide="ignore"):
        sv = 20.0 * np.log10(rec.echoes.astype(np.float64))
    depth = np.broadcast_to(np.arange(n) * res, sv.shape)
    ds = xr.Dataset(
        {"Sv": (("channel", "ping_time", "range_sample"), sv[None])},
        coords={
            "channel": ["852"],
            "ping_time": np.arange(len(rec)),
            "range_sample": np.arange(n),
            "depth": (("channel", "ping_time", "range_sample"), depth[None]),
        },
    )
    skip = round(SKIP_M / res)
    params = {
        "var_name": "Sv",
        "channel": "852",
        "threshold": float(THRESHOLD_DB),
        "offset_m": OFFSET_M,
        "bin_skip_from_surface": skip,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bottom = np.asarray(echopype.mask.detect_seafloor(ds, "basic", params), dtype=np.float64)
    window = (sv[:, skip:] > THRESHOLD_DB) & (sv[:, skip:] < THRESHOLD_DB + 10.0)
    return np.where(window.any(axis=1), bottom, np.nan)


def score(rec, rng: np.ndarray) -> tuple[float, float]:
    """(agreement, false-bottom share) of ranges ``rng`` against the device's."""
    device = rec.profile_range_m
    has = ~np.isnan(device)
    tol = max(0.10, 2 * float(rec.range_m[0]) / rec.n_samples) + 1e-9
    ok = np.abs(rng - device) <= tol
    return float(ok[has].mean()), float((~np.isnan(rng[~has])).mean())


@pytest.mark.parametrize("path", [ECHOSOUNDER, SCANNING], ids=["cidco", "hanse"])
def test_peer_echopype_basic(path) -> None:
    rec = read_852(path)
    params = nimscore.SCANNING_HEAD_PARAMS if path == SCANNING else {}
    proc = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, **params)
    ours = score(rec, proc.process_batch(rec.echoes).range_m)
    rule_off = {**params, "bed_ring_rel": 0.0, "bed_min_excess": 0.0}
    off = nimscore.EchoProcessor(float(rec.range_m[0]), rec.n_samples, **rule_off)
    ours_off = score(rec, off.process_batch(rec.echoes).range_m)
    peer = score(rec, echopype_basic(rec))
    print(
        f"\n{path.name}: agreement / false bottoms (device: "
        f"{int((~np.isnan(rec.profile_range_m)).sum())} with, "
        f"{int(np.isnan(rec.profile_range_m).sum())} without)\n"
        f"  nimscore robust{' (scanning preset)' if params else ''}: "
        f"{ours[0]:.1%} / {ours[1]:.1%}\n"
        f"  nimscore, no-bottom rule off: {ours_off[0]:.1%} / {ours_off[1]:.1%}\n"
        f"  echopype basic (FS-6 dB, skip {SKIP_M} m, offset {OFFSET_M}): "
        f"{peer[0]:.1%} / {peer[1]:.1%}"
    )
    for a, f in (ours, ours_off, peer):
        assert 0.0 <= a <= 1.0 and 0.0 <= f <= 1.0
    assert ours[1] <= ours_off[1]  # the rule only ever removes bottoms
