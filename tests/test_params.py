"""Parameters are defined once, in the Rust core: the Python dicts and the
reference's dataclasses read or agree with ``_core.seed_defaults()`` /
``_core.robust_defaults()``."""

from __future__ import annotations

import dataclasses

import pytest

import nimscore
from nimscore import _core
from nimscore import reference as ref
from nimscore.errors import InputError, InputTypeError


def test_reference_dataclasses_default_to_the_core():
    assert dataclasses.asdict(ref.SeedParams()) == _core.seed_defaults()
    assert dataclasses.asdict(ref.RobustParams()) == _core.robust_defaults()
    # Same types too: an integer parameter is an integer in both.
    for cls, core in (
        (ref.SeedParams, _core.seed_defaults()),
        (ref.RobustParams, _core.robust_defaults()),
    ):
        for f in dataclasses.fields(cls):
            assert type(getattr(cls(), f.name)) is type(core[f.name]), f.name


def test_python_dicts_are_the_core_defaults():
    assert nimscore.SEED_PARAMS == _core.seed_defaults()
    robust = _core.robust_defaults()
    metres = {"expected": "expected_m", "er_window": "er_window_m"}
    assert set(nimscore.ROBUST_PARAMS) == {metres.get(k, k) for k in robust}
    for k, v in robust.items():
        assert nimscore.ROBUST_PARAMS[metres.get(k, k)] == (None if k in metres else v)
    assert set(nimscore.SCANNING_HEAD_PARAMS) <= set(nimscore.ROBUST_PARAMS)


def test_every_default_is_accepted_as_a_keyword():
    for mode, params in (("seed", nimscore.SEED_PARAMS), ("robust", nimscore.ROBUST_PARAMS)):
        p = nimscore.EchoProcessor(10.0, mode=mode, **params)
        assert p.params == params


@pytest.mark.parametrize("key", sorted(_core.seed_defaults()))
def test_core_names_each_seed_parameter(key):
    # Every key reaches the core, which names it when the value is bad.
    value = -1 if isinstance(_core.seed_defaults()[key], int) else float("nan")
    with pytest.raises(InputError) as info:
        _core.EchoProcessor("seed", 10.0, 500, {key: value})
    assert info.value.argument == key


def test_core_refuses_unknown_and_mistyped_parameters():
    with pytest.raises(InputError) as info:
        _core.EchoProcessor("seed", 10.0, 500, {"k_sigma": 1.0})
    assert info.value.argument == "params"
    with pytest.raises(InputTypeError) as info:
        _core.EchoProcessor("robust", 10.0, 500, {"gap": "8"})
    assert info.value.argument == "gap"
