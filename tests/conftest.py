"""Shared fixtures: the real Imagenex recordings in tests/data/real (licences beside them)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# "ci" (loaded by default, what CI runs): few examples, the same ones every run.
# "long" (pytest --hypothesis-profile=long, docs/testing.md): a random search of
# 5000 examples per test, new ones each run; a failure prints its seed and blob.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=200, deadline=None)
settings.register_profile(
    "long",
    max_examples=5000,
    deadline=None,
    derandomize=False,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("ci")

REAL = Path(__file__).resolve().parent / "data" / "real"
ECHOSOUNDER = REAL / "cidco-2016-11-18-echosounder.852"
SCANNING = REAL / "hanse2012-scanningsonar.852"


@pytest.fixture(scope="session")
def echosounder():
    """The CIDCO echo-sounder recording (917 pings of 500 samples, 10 m)."""
    from nimscore.io import read_852

    return read_852(ECHOSOUNDER)


@pytest.fixture(scope="session")
def scanning():
    """The HANSE scanning-head recording (1744 pings of 252 samples, 30 m)."""
    from nimscore.io import read_852

    return read_852(SCANNING)
