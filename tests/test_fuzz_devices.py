"""Property-based tests: the device parsers and constructors raise nothing outside nimscore.errors.

Targets: the relay protocol's decoders and encoders, the BlueSentry frame
parser fed random chunks, the NIMS ``parse_position`` / ``parse_done`` /
``interface_path``, and the arguments of every driver's constructor. Each is
given random values of random types; it must return or raise a
:class:`~nimscore.errors.NimscoreError` -- never a bare ``ValueError``,
``TypeError``, ``OverflowError`` or ``MemoryError`` -- and return promptly (a
constructor that opened something is closed again).

``TRIED`` counts the inputs tried per target; run with ``-s`` to see them
(``test_inputs_were_tried`` prints the table).
"""

from __future__ import annotations

import collections
import itertools
import math
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nimscore.devices.bluesentry import protocol as bs
from nimscore.devices.bluesentry.driver import BlueSentry
from nimscore.devices.nims import NimsController
from nimscore.devices.nims.protocol import interface_path, parse_done, parse_position
from nimscore.devices.relay import protocol as relay
from nimscore.devices.relay.driver import RelayBoard, WaterSampler
from nimscore.devices.sonar852 import Sonar852
from nimscore.errors import NimscoreError

TRIED: collections.Counter[str] = collections.Counter()

#: Values of many types: what a caller might pass by mistake.
ANYTHING = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.binary(max_size=12),
    st.lists(st.integers(-300, 300), max_size=10),
    st.tuples(st.booleans(), st.booleans()),
    st.builds(bytearray, st.binary(max_size=4)),
    st.builds(memoryview, st.binary(max_size=4)),
    st.just(object()),
    st.just(float("nan")),
    st.just(2**63),
    st.just(10**12),
)
BYTES_LIKE = st.one_of(
    st.binary(max_size=6),
    st.builds(bytearray, st.binary(max_size=6)),
    st.builds(memoryview, st.binary(max_size=6)),
)
FAST = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _only_nimscore_errors(target: str, call) -> object:
    """``call()``; any exception must be a NimscoreError. Counts the try."""
    TRIED[target] += 1
    t0 = time.monotonic()
    try:
        result = call()
    except NimscoreError:
        return None
    finally:
        assert time.monotonic() - t0 < 5.0, f"{target} took too long"
    return result


# -- relay protocol -----------------------------------------------------------------------
RELAY_DECODERS = {
    "relay.decode_command": relay.decode_command,
    "relay.decode_ack": relay.decode_ack,
    "relay.decode_relay": relay.decode_relay,
    "relay.decode_pattern": relay.decode_pattern,
    "relay.decode_test": relay.decode_test,
    "relay.reply_length": relay.reply_length,
    "relay.encode_pattern": relay.encode_pattern,
    "relay.encode_on": relay.encode_on,
    "relay.encode_off": relay.encode_off,
    "relay.encode_read": relay.encode_read,
    "relay.check_relay": relay.check_relay,
}


@settings(FAST, max_examples=1100)  # about 100 per function
@given(name=st.sampled_from(sorted(RELAY_DECODERS)), value=st.one_of(ANYTHING, BYTES_LIKE))
def test_relay_protocol_raises_only_nimscore_errors(name, value):
    _only_nimscore_errors(name, lambda: RELAY_DECODERS[name](value))


@FAST
@given(data=BYTES_LIKE, expect=ANYTHING)
def test_relay_ack_with_any_flag(data, expect):
    _only_nimscore_errors(
        "relay.decode_ack(expect_ack)", lambda: relay.decode_ack(data, expect_ack=expect)
    )


@FAST
@given(data=st.binary(min_size=2, max_size=2))
def test_every_valid_command_round_trips(data):
    TRIED["relay.decode_command(2 bytes)"] += 1
    try:
        c = relay.decode_command(data)
    except NimscoreError:
        return
    encoders = {"on": relay.encode_on, "off": relay.encode_off, "read": relay.encode_read}
    if c.op in encoders:
        assert encoders[c.op](c.relay) == data


# -- BlueSentry parser ----------------------------------------------------------------------
FRAME = st.builds(
    lambda seq, vals: bs.encode_frame(seq, vals),
    st.integers(0, 0xFFFF),
    st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=8),
)
STREAM = st.lists(
    st.one_of(FRAME, st.binary(max_size=40), st.sampled_from([b"?", b"\r", b"\n", b"-", b" "])),
    max_size=30,
)


@FAST
@given(
    pieces=STREAM,
    cuts=st.lists(st.integers(0, 2000), max_size=20),
    channels=st.one_of(st.none(), st.integers(1, 8)),
)
def test_bluesentry_parser_any_chunks_same_result(pieces, cuts, channels):
    """Random frames and garbage, cut anywhere: no exception, and the same samples."""
    TRIED["bluesentry.feed(chunks)"] += 1
    data = b"".join(pieces)
    whole = bs.AdcFrameParser(channels)
    expected = whole.feed(data)
    parser = bs.AdcFrameParser(channels)
    got = []
    edges = sorted({0, len(data), *(c for c in cuts if c < len(data))})
    for a, b in itertools.pairwise(edges):
        got += parser.feed(data[a:b])
    assert got == expected
    assert (parser.samples, parser.bad_lines, parser.lost_samples, parser.resyncs) == (
        whole.samples,
        whole.bad_lines,
        whole.lost_samples,
        whole.resyncs,
    )


@FAST
@given(value=ANYTHING, channels=ANYTHING)
def test_bluesentry_parser_any_argument(value, channels):
    def call():
        return bs.AdcFrameParser(channels).feed(value)

    _only_nimscore_errors("bluesentry.AdcFrameParser(channels).feed(value)", call)


@FAST
@given(seq=ANYTHING, values=ANYTHING)
def test_bluesentry_encode_frame_any_argument(seq, values):
    _only_nimscore_errors("bluesentry.encode_frame", lambda: bs.encode_frame(seq, values))


# -- NIMS parsers ---------------------------------------------------------------------------
NUMBERISH = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers().map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "1_0", "0x10", "\u0661", "", "+", "--1"]),
)
POSITION_TEXT = st.one_of(
    st.text(max_size=60),
    st.lists(NUMBERISH, max_size=6).map(" ".join),
    st.lists(st.lists(NUMBERISH, max_size=5).map(" ".join), max_size=3).map("\n".join),
)


@FAST
@given(content=st.one_of(POSITION_TEXT, ANYTHING))
def test_parse_position_any_content(content):
    result = _only_nimscore_errors("nims.parse_position", lambda: parse_position(content))
    if result is not None:
        assert len(result) == 4 and all(math.isfinite(v) for v in result)


@FAST
@given(
    content=st.one_of(
        st.text(max_size=20), st.sampled_from(["0", "1", " 1\n", "01", "1.0", "\uff11"]), ANYTHING
    )
)
def test_parse_done_any_content(content):
    result = _only_nimscore_errors("nims.parse_done", lambda: parse_done(content))
    assert result in (None, True, False)


@FAST
@given(name=st.one_of(st.text(alphabet="./\\ab\0", max_size=10), ANYTHING))
def test_interface_path_stays_inside(name):
    result = _only_nimscore_errors(
        "nims.interface_path", lambda: interface_path("/folder", name, "f")
    )
    if result is not None:
        assert isinstance(result, Path) and ".." not in result.parts
        assert result.parts[:2] == ("/", "folder") and len(result.parts) > 2


# -- driver constructors --------------------------------------------------------------------
PORTS = st.one_of(
    st.sampled_from(["loop://", "", "/nonexistent/port", "bogus://x"]),
    st.none(),
    st.integers(),
    st.binary(max_size=4),
)
SLOW = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _construct(target: str, factory) -> None:
    obj = _only_nimscore_errors(target, factory)
    if obj is not None:
        obj.close()


@SLOW
@given(port=PORTS, baudrate=ANYTHING, timeout=ANYTHING, acks=ANYTHING, ack_grace=ANYTHING)
def test_relay_board_arguments(port, baudrate, timeout, acks, ack_grace):
    _construct(
        "RelayBoard(...)",
        lambda: RelayBoard(
            port, baudrate=baudrate, timeout=timeout, acks=acks, ack_grace=ack_grace
        ),
    )


@SLOW
@given(
    port=PORTS,
    settings_=ANYTHING,
    timeout=ANYTHING,
    retries=ANYTHING,
    head_id=ANYTHING,
    check=ANYTHING,
)
def test_sonar852_arguments(port, settings_, timeout, retries, head_id, check):
    _construct(
        "Sonar852(...)",
        lambda: Sonar852(
            port, settings_, timeout=timeout, retries=retries, head_id=head_id, check_position=check
        ),
    )


@SLOW
@given(
    port=PORTS,
    channels=ANYTHING,
    rate_hz=ANYTHING,
    timeout=ANYTHING,
    capacity=ANYTHING,
    attempts=ANYTHING,
    delay=ANYTHING,
    rfcomm=ANYTHING,
    mask=ANYTHING,
)
def test_bluesentry_arguments(
    port, channels, rate_hz, timeout, capacity, attempts, delay, rfcomm, mask
):
    _construct(
        "BlueSentry(...)",
        lambda: BlueSentry(
            port,
            channels=channels,
            rate_hz=rate_hz,
            timeout=timeout,
            capacity=capacity,
            reconnect_attempts=attempts,
            reconnect_delay=delay,
            rfcomm_channel=rfcomm,
            power_mask=mask,
        ),
    )


@SLOW
@given(
    folder=st.one_of(st.just("TMP"), ANYTHING),
    name=st.one_of(st.text(max_size=8), ANYTHING),
    poll=ANYTHING,
)
def test_nims_controller_arguments(folder, name, poll):
    with tempfile.TemporaryDirectory() as tmp:
        where = tmp if folder == "TMP" else folder
        _construct(
            "NimsController(...)", lambda: NimsController(where, position_file=name, poll_s=poll)
        )


@SLOW
@given(relay_=ANYTHING, pulse=ANYTHING, attempts=ANYTHING, verify=ANYTHING, poll=ANYTHING)
def test_water_sampler_arguments(relay_, pulse, attempts, verify, poll):
    with RelayBoard("loop://") as board:
        _only_nimscore_errors(
            "WaterSampler(...)",
            lambda: WaterSampler(
                board, relay_, pulse, off_attempts=attempts, verify=verify, poll_s=poll
            ),
        )


@pytest.mark.parametrize("capacity", [10**12, 2**62, 2**63])
def test_bluesentry_capacity_is_bounded_before_allocating(capacity):
    from nimscore.errors import InputError

    with pytest.raises(InputError) as info:
        BlueSentry("loop://", capacity=capacity)
    assert info.value.argument == "capacity"


def test_inputs_were_tried(capsys):
    """Runs last in this file: every target was tried; prints the counts."""
    if not TRIED:
        return  # run alone: nothing to count
    with capsys.disabled():
        print()
        for target, n in sorted(TRIED.items()):
            print(f"  {n:5d}  {target}")
    assert all(n >= 50 for n in TRIED.values()), TRIED
