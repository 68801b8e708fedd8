"""nimscore.validate: every check raises only the documented errors, naming the argument."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nimscore import validate
from nimscore.errors import InputError, InputTypeError

ANY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**500), max_value=10**500),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.binary(max_size=5),
    st.lists(st.integers(), max_size=3),
)


@pytest.mark.parametrize(
    "check",
    [
        validate.integer,
        validate.real,
        validate.finite,
        validate.positive,
        validate.nonnegative,
        validate.timeout,
        validate.flag,
        validate.threads,
    ],
)
@given(value=ANY)
def test_any_value_passes_or_raises_a_named_input_error(check, value) -> None:
    try:
        check("arg", value)
    except (InputError, InputTypeError) as exc:
        assert exc.argument == "arg"


def test_huge_ints_are_refused_by_value_not_by_overflow() -> None:
    with pytest.raises(InputError, match="float64 range"):
        validate.real("x", 10**400)
    assert validate.integer("n", 10**400) == 10**400  # Python ints are exact
    with pytest.raises(InputError):
        validate.integer("n", 10**400, hi=2**63 - 1)


def test_timeouts_must_be_finite_and_positive() -> None:
    for bad in (0, -1.0, math.inf, math.nan):
        with pytest.raises(InputError) as info:
            validate.timeout("timeout", bad)
        assert info.value.argument == "timeout"


@given(value=ANY)
def test_array_passes_or_raises_a_named_error(value) -> None:
    try:
        out = validate.array("a", value, np.float64, ndim=None)
    except (InputError, InputTypeError) as exc:
        assert exc.argument == "a"
    else:
        assert out.dtype == np.float64 and out.flags.c_contiguous
