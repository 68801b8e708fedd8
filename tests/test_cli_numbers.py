"""Every numeric option of every ``nimscore`` command is checked when it is parsed
(issue 26): finite, within its declared range, refused with one line on stderr
starting with ``nimscore`` and exit 2, never a traceback.

* the issue's examples as real ``python -m nimscore`` subprocesses (these failed
  before: a traceback, a hang, or the value accepted);
* an inventory: every option whose type is numeric (or whose default is a number)
  has a declared rule (:class:`nimscore.cli._numbers.ValueRule`) or choices;
* a fuzz of every such option of every sub-command (edge values and hypothesis
  draws): the real parser's ``parse_args`` only -- no command runs -- and what parses
  keeps the option's rule, what does not is a clean exit 2 with one line;
* the CLI's ranges agree with the library's checks (sound speed, temperature, the
  survey plan);
* a few quick commands run in-process at their edge values.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nimscore.cli import build_parser, main
from nimscore.cli._common import subparsers
from nimscore.cli._numbers import SEED, SOUND_SPEED, TCP_PORT, WATER_TEMP, Number, ValueRule
from nimscore.cli.plan_args import plan_from_args
from nimscore.errors import InputError
from nimscore.sound import fresh_water_sound_speed, range_scale
from nimscore.survey.config import DEFAULT_PLAN

ROOT = Path(__file__).resolve().parents[1]
RECORDING = sorted((ROOT / "tests" / "data" / "real").glob("*.852"))[0]
PARSER = build_parser()

# -- the issue's examples, as a user runs them ------------------------------------------

#: The examples of issue 26 (and the two values it found accepted).
ISSUE_EXAMPLES = [
    ["survey", "--absorption", "nan", "--no-plots", "--out", "{tmp}/s"],
    ["calibrate", "--speed", "0", "--out", "{tmp}/c"],
    ["calibrate", "--seed", "-1", "--out", "{tmp}/c"],
    ["sim", "sonar", "--tcp", "70000", "--seconds", "5"],
    ["sonar", "ping", "--port", "loop://", "--timeout", "1e308"],
    ["relay", "pulse", "1", "--seconds", "1e308", "--port", "loop://"],
    ["sonar", "record", "--port", "loop://", "--out", "{tmp}/r.852", "--count", "-1"],
]


def _one_line_refusal(code: object, err: str) -> None:
    """Exit 2, one line on stderr that starts with ``nimscore``, no traceback."""
    assert code == 2, (code, err)
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("nimscore"), err


@pytest.mark.parametrize("argv", ISSUE_EXAMPLES, ids=[" ".join(a[:4]) for a in ISSUE_EXAMPLES])
def test_the_issues_examples_are_refused_by_the_command(tmp_path, argv):
    args = [a.format(tmp=tmp_path) for a in argv]
    res = subprocess.run(
        [sys.executable, "-m", "nimscore", *args], capture_output=True, text=True, timeout=60
    )
    _one_line_refusal(res.returncode, res.stderr)
    assert res.stdout == ""
    assert list(tmp_path.iterdir()) == []  # nothing written, nothing opened


#: More refusals the adversarial pass found, parsed in-process (each: exit 2, one line).
REFUSED = [
    ["survey", "--absorption", "inf"],
    ["survey", "--absorption", "0.123"],  # the 852's steps of 0.01
    ["survey", "--absorption", "2.53"],  # would send 0xFD
    ["survey", "--sound-speed", "nan"],
    ["survey", "--water-temp", "-inf"],
    ["survey", "--world-sound-speed", "1e308"],
    ["survey", "--speed", "0"],
    ["survey", "--speed", "inf"],
    ["survey", "--speed", "1e-300"],  # the simulated 852's sleep overflowed in its thread
    ["survey", "--seed", "-1"],
    ["survey", "--seed", str(2**64)],
    ["survey", "--start=-1e308", "--stop", "1e308"],
    ["survey", "--spacing", "0"],
    ["survey", "--spacing", "1e-400"],  # 0.0 once parsed
    ["survey", "--spacing", "5e-324"],  # 20 km / 5e-324 overflowed the plan's count
    ["survey", "--positions", "0,nan,4"],
    ["survey", "--pings", "0"],
    ["survey", "--pulse", "253"],
    ["survey", "--gain", "41"],
    ["survey", "--range", "7"],
    ["survey", "--mount-offset", "0", "0", "nan"],
    ["survey", "--mount-rpy", "0", "181", "0"],
    ["survey", "--scan-angles", "-45", "45", "99999"],
    ["survey", "--checkpoint-every", "0"],
    ["survey", "--sediment-pings", "-1"],
    ["reprocess", "OUT", "--sound-speed", "inf"],
    ["calibrate", "--length", "inf"],
    ["calibrate", "--spacing", "nan"],
    ["calibrate", "--slip", "-1"],
    ["sim", "sonar", "--seconds", "1e308"],
    ["sim", "sonar", "--timing", "nan"],
    ["sim", "relay", "--tcp", "-1"],
    ["sim", "relay", "--mode", "256"],
    ["sim", "rig", "--nims-dir", "d", "--speed", "inf"],
    ["sonar", "ping", "--port", "loop://", "--timeout", "0"],
    ["sonar", "ping", "--port", "loop://", "--timeout", "nan"],
    ["sonar", "ping", "--port", "loop://", "--range", "15"],
    ["sonar", "ping", "--port", "loop://", "--train", "4"],
    ["sonar", "record", "--port", "loop://", "--out", "r.852", "--count", "0"],
    ["relay", "on", "9", "--port", "loop://"],
    ["relay", "test", "--port", "loop://", "--baudrate", "0"],
    ["relay", "test", "--port", "loop://", "--timeout", "inf"],
    ["relay", "pulse", "1", "--port", "loop://", "--seconds", "0"],
    ["ranges", "f.852", "--sound-speed", "1000"],
    ["echogram", "f.852", "--water-temp", "nan"],
    ["archive", "x", "--out", "a.zarr", "--workers", "0"],
    ["convert", "f.852", "--to", "nc", "--utc-offset", "nan"],
]


def _parse(argv: list[str]) -> tuple[argparse.Namespace | None, object, str]:
    """``PARSER.parse_args(argv)``: (namespace, None, "") or (None, exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return PARSER.parse_args(argv), None, ""
        except SystemExit as exc:
            return None, exc.code, err.getvalue()


@pytest.mark.parametrize("argv", REFUSED, ids=[" ".join(a) for a in REFUSED])
def test_refused_when_parsed(argv):
    ns, code, err = _parse(argv)
    assert ns is None, f"accepted: {argv}"
    _one_line_refusal(code, err)
    assert ": error: argument " in err, err  # names the option (or the relay number)


def test_a_refusal_says_the_rule_and_the_value():
    _, _, err = _parse(["survey", "--absorption", "nan"])
    assert err.startswith("nimscore survey: error: argument --absorption: must be a finite ")
    assert "0..2.55 dB/m" in err and "'nan'" in err and "--help" in err
    _, _, err = _parse(["sonar", "ping", "--port", "loop://", "--range", "15"])
    assert "range_m" in err  # the library's own check, named as the library names it


def test_help_still_works_and_states_the_ranges():
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as info:
        PARSER.parse_args(["sonar", "ping", "--help"])
    assert info.value.code == 0
    text = " ".join(out.getvalue().split())
    assert "usage: nimscore sonar ping" in text
    assert "[a finite number > 0 and <= 3600 s]" in text and "(default: 0.5)" in text


# -- the inventory ------------------------------------------------------------------------


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def numeric_options() -> list[tuple[argparse.ArgumentParser, argparse.Action]]:
    """Every (sub-command, action) whose value is a number, in every sub-command."""
    found = []
    for p in subparsers(PARSER):
        if any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
            continue  # a group of commands (sonar, sim, relay): its children are walked
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._StoreConstAction)):
                continue  # flags (store_true is a store_const)
            numeric = (
                a.type in (int, float)
                or isinstance(a.type, ValueRule)
                or (a.type is None and _is_number(a.default))
            )
            if numeric:
                found.append((p, a))
    return found


NUMERIC = numeric_options()
IDS = [
    f"{p.prog.removeprefix('nimscore ')} {(a.option_strings or [a.dest])[0]}" for p, a in NUMERIC
]


def test_every_numeric_option_has_a_rule_or_choices():
    assert len(NUMERIC) >= 70, IDS  # every sub-command's, nested ones included
    loose = [i for (p, a), i in zip(NUMERIC, IDS, strict=True)
             if not isinstance(a.type, ValueRule) and a.choices is None]  # fmt: skip
    assert loose == []
    for wanted in ("sim sonar --tcp", "sonar ping --timeout", "relay pulse --seconds",
                   "sonar record --count", "calibrate --speed", "survey --absorption",
                   "relay on relay", "archive --workers", "convert --utc-offset"):  # fmt: skip
        assert wanted in IDS


def test_every_default_keeps_its_rule():
    for (_, a), name in zip(NUMERIC, IDS, strict=True):
        if a.default is not None and a.default != argparse.SUPPRESS:
            assert _kept(a, a.default), name
        if a.const is not None:
            assert _kept(a, a.const), name


def _kept(action: argparse.Action, value: Any) -> bool:
    """Whether a parsed value keeps the action's rule (or its choices)."""
    values = value if isinstance(value, list) else [value]
    if action.nargs == 3:
        assert isinstance(value, list) and len(value) == 3
    for v in values:
        if isinstance(action.type, ValueRule):
            if not action.type.accepts(v):
                return False
        elif action.choices is not None:
            if v not in action.choices:
                return False
        else:
            return False
        if isinstance(v, float) and not math.isfinite(v):
            return False
    return True


def test_the_docs_table_states_every_rule():
    rows = {}
    for line in (ROOT / "docs" / "cli-numbers.md").read_text(encoding="utf-8").splitlines():
        if line.startswith("| `"):
            name, rule = line.strip("| ").split(" | ")
            rows[name.split("`")[1]] = rule
    for (_, a), name in zip(NUMERIC, IDS, strict=True):
        rule = a.type.describe() if isinstance(a.type, ValueRule) else None
        rule = rule or "one of " + ", ".join(map(str, a.choices or ()))
        assert rows.pop(name, None) == rule, name
    assert rows == {}  # no option the parser no longer has


# -- the fuzz: parse only -----------------------------------------------------------------


def _valid_text(action: argparse.Action) -> str:
    """A value the action takes (for the required arguments around the fuzzed one)."""
    if action.choices is not None:
        return str(next(iter(action.choices)))
    rule = action.type
    if isinstance(rule, Number):
        for c in (action.default, rule.lo, rule.hi, 1, 0):
            if c is not None and _is_number(c):
                text = str(int(c)) if rule.kind is int else str(float(c))
                try:
                    rule(text)
                    return text
                except argparse.ArgumentTypeError:
                    continue
    return "x"


def _argv(p: argparse.ArgumentParser, fuzzed: argparse.Action, values: list[str]) -> list[str]:
    """The sub-command's path, its required arguments, the fuzzed option with ``values``."""
    argv = p.prog.split()[1:]
    positionals: list[str] = []
    for a in p._actions:
        if a is fuzzed:
            continue
        if not a.option_strings and a.dest != "help":
            positionals.append(_valid_text(a))
        elif a.required:
            argv += [a.option_strings[0], _valid_text(a)]
    if fuzzed.option_strings:
        flag = fuzzed.option_strings[0]
        if fuzzed.nargs == 3:
            argv += [flag, *values]
        else:
            argv.append(f"{flag}={values[0]}")  # a value like -inf is not taken as an option
        return argv + positionals
    return argv + positionals + ["--", values[0]]  # the positional itself


def check_option(p: argparse.ArgumentParser, action: argparse.Action, values: list[str]) -> None:
    """Parse; a value that parses keeps the rule, a refusal is one clean line."""
    ns, code, err = _parse(_argv(p, action, values))
    if ns is None:
        _one_line_refusal(code, err)
        return
    value = getattr(ns, action.dest)
    assert _kept(action, value), (p.prog, action.dest, values, value)


#: The issue's edge values, and a few more that have bitten parsers.
EDGES = ["nan", "NaN", "inf", "-inf", "+inf", "infinity", "1e308", "-1e308", "1e309", "-1", "0",
         "-0", "0.0", "1", "70000", "65535", "65536", str(2**32), str(2**32 - 1), str(2**63),
         str(-(2**63)), "9" * 5000, "1e-320", "0.001", "3600.0001", "1_000", " 5 ", "0x10", "1e3",
         "", " ", "abc", "1,2", "--", "-", "\x00", "5\n"]  # fmt: skip


@pytest.mark.parametrize(("p", "action"), NUMERIC, ids=IDS)
def test_edge_values_of_every_numeric_option(p, action):
    for v in EDGES:
        check_option(p, action, [v] * (3 if action.nargs == 3 else 1))


_number_text = st.one_of(
    st.sampled_from(EDGES),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e6, max_value=1e6).map(lambda x: f"{x:g}"),
    st.integers().map(str),
    st.integers(min_value=-300, max_value=70_000).map(str),
    st.text(max_size=12),
)


@pytest.mark.parametrize(("p", "action"), NUMERIC, ids=IDS)
@settings(max_examples=40, deadline=None)
@given(values=st.lists(_number_text, min_size=3, max_size=3))
def test_fuzz_every_numeric_option(p, action, values):
    check_option(p, action, values if action.nargs == 3 else values[:1])


# -- the CLI agrees with the library --------------------------------------------------------


def test_sound_speed_and_temperature_agree_with_the_library():
    for c in (SOUND_SPEED.lo, SOUND_SPEED.hi):
        assert range_scale(SOUND_SPEED(str(c))) > 0
    for c in (SOUND_SPEED.lo - 0.01, SOUND_SPEED.hi + 0.01):
        with pytest.raises(InputError):
            range_scale(c)
        assert not SOUND_SPEED.accepts(c)
    for t in (WATER_TEMP.lo, WATER_TEMP.hi):
        assert fresh_water_sound_speed(WATER_TEMP(str(t))) > 0
    for t in (WATER_TEMP.lo - 0.01, WATER_TEMP.hi + 0.01):
        with pytest.raises(InputError):
            fresh_water_sound_speed(t)
    import numpy as np

    for s in ("0", str(2**32 - 1)):
        np.random.default_rng(SEED(s))
    assert TCP_PORT("0") == 0 and TCP_PORT("65535") == 65535


#: Survey flags at the ends of their CLI ranges: the plan the library builds takes them.
PLAN_EDGES = [
    ["--pings", "1"], ["--pings", "1000"], ["--gain", "0"], ["--gain", "40"],
    ["--pulse", "1"], ["--pulse", "255"], ["--absorption", "0"], ["--absorption", "2.55"],
    ["--mount-offset", "-5", "5", "0"], ["--mount-rpy", "-180", "180", "0"],
    ["--scan-z", "0"], ["--scan-z", "100"], ["--pings-per-angle", "100"], ["--scans", "100"],
    ["--checkpoint-every", "1"], ["--checkpoint-every", "10000"], ["--sediment-pings", "0"],
    ["--sediment-pings", "1000"], ["--sediment-gain", "40"], ["--sound-speed", "1300"],
    ["--water-temp", "95"], ["--clearance", "100"], ["--max-payload-z", "100"],
    ["--scan-angles", "-210", "210", "3"], ["--start", "-10000", "--stop", "10000",
    "--spacing", "10000"], ["--positions=-10000,10000"], ["--range", "50"],
    ["--sediment-range", "auto"],
]  # fmt: skip


@pytest.mark.parametrize("flags", PLAN_EDGES, ids=[" ".join(f) for f in PLAN_EDGES])
def test_survey_flags_at_their_ends_make_a_plan(flags):
    ns, _, err = _parse(["survey", *flags])
    assert ns is not None, err
    plan_from_args(ns, DEFAULT_PLAN)  # the library's checks take them


# -- quick commands, in-process, at their edges ---------------------------------------------


@pytest.mark.parametrize(
    "flags",
    [
        ["--sound-speed", "1300"],
        ["--sound-speed", "1700"],
        ["--water-temp", "0"],
        ["--water-temp", "95"],
        ["--water-temp=-0"],
    ],
)
def test_ranges_runs_at_the_ends_of_its_ranges(flags, capsys):
    assert main(["ranges", str(RECORDING), *flags]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("ping\t") and len(out) > 1


def test_main_refuses_in_process_with_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["ranges", str(RECORDING), "--sound-speed", "nan"])
    _one_line_refusal(info.value.code, capsys.readouterr().err)


def test_the_longest_finest_transect_is_refused_by_the_plan_not_a_traceback(tmp_path, caplog):
    argv = ["survey", "--start=-10000", "--stop", "10000", "--spacing", "0.001"]
    assert main([*argv, "--out", str(tmp_path / "s"), "--no-plots"]) == 2
    assert "at most 100000" in caplog.text
    assert not (tmp_path / "s").exists()


def test_calibrate_at_edge_values(tmp_path, capsys):
    argv = ["calibrate", "--out", str(tmp_path), "--seed", str(2**32 - 1), "--slip", "0"]
    assert main([*argv, "--speed", "0.5"]) == 0  # the fastest the 200 Hz sensor reads
    assert "nimscore calibration" in capsys.readouterr().out


def test_simulators_start_and_stop_at_edge_values(capsys):
    assert main(["sim", "sonar", "--tcp", "--seconds", "0.05", "--seed", str(2**32 - 1),
                 "--timing", "0"]) == 0  # fmt: skip
    assert capsys.readouterr().out.startswith("socket://127.0.0.1:")
    assert main(["sim", "relay", "--tcp=0", "--seconds", "0.05", "--mode", "0"]) == 0
    assert capsys.readouterr().out.startswith("socket://127.0.0.1:")
