"""The field configuration file (survey/config.py) and the plan flags (cli/plan_args.py):
every table and key, refusals naming the key, the round trip, flags over the file."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from nimscore.cli.plan_args import add_plan_arguments, plan_from_args
from nimscore.devices.sonar852.protocol import SonarSettings
from nimscore.errors import FormatError, InputError
from nimscore.survey.config import DEFAULT_PLAN, config_text, load_config, write_config
from nimscore.survey.plan import Mount, SurveyPlan

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "field.toml"

# Every key of the schema, none at its default.
FULL = """
version = 1
[transect]
start_m = 1.0
stop_m = 11.0
spacing_m = 2.5
[profile]
enabled = false
pings = 7
first_guess_m = 2.5
[sonar]
range_m = 20
gain_db = 20
pulse_us = 150
absorption_db_m = 0.1
data_points = 252
frequency_khz = 850
switch_delay_ms = 10
[water]
temperature_c = 8.5
[mount]
offset_m = [0.1, -0.2, 0.3]
roll_deg = 1.5
pitch_deg = -2.0
yaw_deg = 90.0
[payload]
shallow_z_m = 0.2
clearance_m = 0.5
max_z_m = 2.5
[scan]
enabled = false
arc_deg = [-30, 30, 6]
range_m = 5
payload_z_m = 0.4
pings_per_angle = 3
repeats = 2
checkpoint_every = 9
[devices]
port = "socket://localhost:4001"
nims_dir = "/mnt/nims"
"""


def write(tmp_path: Path, text: str, name: str = "field.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def refused(doc: dict | str | Path, key: str, *words: str) -> str:
    """Loading ``doc`` raises InputError whose argument is ``key``; returns the message."""
    with pytest.raises(InputError) as info:
        load_config(doc)
    assert info.value.argument == key, str(info.value)
    for w in words:
        assert w in str(info.value)
    return str(info.value)


def test_every_table_and_key(tmp_path):
    plan = load_config(write(tmp_path, FULL))
    assert plan.positions_m == (1.0, 3.5, 6.0, 8.5, 11.0)
    assert (plan.profile, plan.pings, plan.first_guess_m) == (False, 7, 2.5)
    assert plan.range_m == 20
    assert plan.settings == SonarSettings(
        start_gain_db=20, pulse_us=150, absorption_db_m=0.1, data_points=252,
        frequency_khz=850, switch_delay_ms=10,
    )  # fmt: skip
    assert (plan.water_temp_c, plan.sound_speed_m_s) == (8.5, None)
    assert plan.mount == Mount((0.1, -0.2, 0.3), 1.5, -2.0, 90.0)
    assert (plan.shallow_z_m, plan.clearance_m, plan.max_payload_z_m) == (0.2, 0.5, 2.5)
    assert plan.scan is False
    assert plan.scan_angles_deg == (-30, -24, -18, -12, -6, 0, 6, 12, 18, 24, 30)
    assert (plan.scan_range_m, plan.scan_payload_z_m) == (5, 0.4)
    assert (plan.pings_per_angle, plan.scans, plan.checkpoint_every) == (3, 2, 9)
    assert (plan.port, plan.nims_dir) == ("socket://localhost:4001", "/mnt/nims")


def test_other_spellings():
    plan = load_config({
        "transect": {"positions_m": [0, 2, 4.5]},
        "sonar": {"range_m": "auto"},
        "water": {"sound_speed_m_s": 1481},
        "scan": {"angles_deg": [-3, 0, 9]},
        "devices": {"port": "/dev/ttyUSB0"},
    })  # fmt: skip
    assert plan.positions_m == (0.0, 2.0, 4.5)
    assert plan.range_m is None and plan.sound_speed_m_s == 1481.0
    assert plan.scan_angles_deg == (-3, 0, 9) and plan.port == "/dev/ttyUSB0"


def test_left_out_keeps_the_base():
    base = DEFAULT_PLAN.with_(pings=9, port="loop://")
    plan = load_config({"sonar": {"gain_db": 3}}, base)
    assert plan == base.with_(settings=base.settings.with_(start_gain_db=3))
    assert load_config({}) == DEFAULT_PLAN
    only_spacing = load_config({"transect": {"spacing_m": 10.0}})
    assert only_spacing.positions_m == (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)


def test_example_file_loads():
    plan = load_config(EXAMPLE)
    assert plan.port == "/dev/ttyUSB0" and plan.nims_dir
    assert plan.water_temp_c == 14.0 and plan.mount.offset_m == (0.0, 0.0, -0.12)
    assert len(plan.positions_m) == 36


@pytest.mark.parametrize(
    "plan",
    [
        DEFAULT_PLAN,
        SurveyPlan(
            positions_m=(0.0, 2.0, 4.5, 10.25),
            pings=3,
            settings=SonarSettings(
                start_gain_db=30,
                pulse_us=50,
                absorption_db_m=0.35,
                data_points=252,
                frequency_khz=850,
            ),
            range_m=30,
            profile=False,
            scans=2,
            scan_angles_deg=(-9, 0, 3, 12),
            scan_payload_z_m=0.5,
            scan_range_m=20,
            pings_per_angle=2,
            sound_speed_m_s=1487.5,
            mount=Mount((0.05, -0.1, -0.2), roll_deg=-3.0, pitch_deg=12.5, yaw_deg=180.0),
            shallow_z_m=0.15,
            clearance_m=0.6,
            max_payload_z_m=4.0,
            first_guess_m=3.0,
            sediment_pings=8,
            sediment_range_m=20,
            sediment_gain_db=4,
            checkpoint_every=2,
            port="socket://robot.local:4001",
            nims_dir='C:\\NIMS "field"\\motion',
        ),
        SurveyPlan.transect(0.3, 69.9, 0.7, water_temp_c=4.0, scan=False),
        SurveyPlan(positions_m=(5.0,), scan_angles_deg=(0,)),
    ],
    ids=["default", "explicit", "transect", "one-position"],
)
def test_round_trip(tmp_path, plan):
    path = write_config(tmp_path / "config.toml", plan)
    assert path == tmp_path / "config.toml"
    assert load_config(path) == plan
    assert not list(tmp_path.glob("*.tmp"))


def test_sediment_table_sets_the_extra_pings():
    plan = load_config({"sediment": {"pings": 0, "range_m": "auto", "gain_db": "sonar"}})
    assert (plan.sediment_pings, plan.sediment_range_m, plan.sediment_gain_db) == (0, None, None)
    plan = load_config({"sediment": {"pings": 3, "range_m": 30, "gain_db": 0}})
    assert (plan.sediment_pings, plan.sediment_range_m, plan.sediment_gain_db) == (3, 30, 0)
    assert plan.sediment_settings(30).start_gain_db == 0
    assert plan.sediment_settings(30).range_m == 30


def test_written_explicit_positions_stay_explicit(tmp_path):
    text = config_text(SurveyPlan(positions_m=(0.0, 2.0, 4.5)))
    assert "positions_m = [0.0, 2.0, 4.5]" in text and "spacing_m" not in text


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"transekt": {}}, "transekt"),
        ({"gain_db": 12}, "gain_db"),
        ({"transect": {"spacing": 2.0}}, "transect.spacing"),
        ({"sonar": {"gain": 12}}, "sonar.gain"),
        ({"mount": {"offset_m": [0, 0, 0], "rotation": 1}}, "mount.rotation"),
        ({"devices": {"port": "/dev/ttyUSB0", "baud": 9600}}, "devices.baud"),
    ],
)
def test_unknown_keys_are_named(doc, key):
    refused(doc, key, "unknown")


def test_unknown_nested_key_in_a_file(tmp_path):
    msg = refused(write(tmp_path, "[scan]\nenabled = true\n[scan.extra]\nx = 1\n"), "scan.extra")
    assert "known:" in msg


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"transect": {"spacing_m": -2.0}}, "transect.spacing_m"),
        ({"transect": {"spacing_m": 0}}, "transect.spacing_m"),
        ({"transect": {"start_m": 10.0, "stop_m": 5.0}}, "transect.stop_m"),
        ({"transect": {"positions_m": [0.0, 4.0, 2.0]}}, "transect.positions_m"),
        ({"transect": {"positions_m": []}}, "transect.positions_m"),
        ({"sonar": {"gain_db": 41}}, "sonar.gain_db"),
        ({"sonar": {"gain_db": -1}}, "sonar.gain_db"),
        ({"sonar": {"pulse_us": 253}}, "sonar.pulse_us"),
        ({"sonar": {"range_m": 15}}, "sonar.range_m"),
        ({"sonar": {"range_m": "automatic"}}, "sonar.range_m"),
        ({"sonar": {"data_points": 300}}, "sonar.data_points"),
        ({"sonar": {"frequency_khz": 700}}, "sonar.frequency_khz"),
        ({"sonar": {"absorption_db_m": 0.123}}, "sonar.absorption_db_m"),
        ({"water": {"temperature_c": -5.0}}, "water.temperature_c"),
        ({"water": {"sound_speed_m_s": 340.0}}, "water.sound_speed_m_s"),
        ({"mount": {"offset_m": [0.0, 0.0]}}, "mount.offset_m"),
        ({"mount": {"offset_m": [0.0, 9.0, 0.0]}}, "mount.offset_m[1]"),
        ({"mount": {"yaw_deg": 270.0}}, "mount.yaw_deg"),
        ({"payload": {"max_z_m": 0.05}}, "payload.max_z_m"),
        ({"payload": {"clearance_m": 0.0}}, "payload.clearance_m"),
        ({"scan": {"arc_deg": [-45, 45, 0]}}, "scan.arc_deg"),
        ({"scan": {"arc_deg": [-45, 45]}}, "scan.arc_deg"),
        ({"scan": {"angles_deg": [0, 4]}}, "scan.angles_deg"),
        ({"scan": {"range_m": 7}}, "scan.range_m"),
        ({"scan": {"repeats": 0}}, "scan.repeats"),
        ({"scan": {"checkpoint_every": 0}}, "scan.checkpoint_every"),
        ({"sediment": {"pings": -1}}, "sediment.pings"),
        ({"sediment": {"range_m": 7}}, "sediment.range_m"),
        ({"sediment": {"gain_db": 41}}, "sediment.gain_db"),
        ({"sediment": {"gain_db": "auto"}}, "sediment.gain_db"),
        ({"profile": {"pings": 0}}, "profile.pings"),
        ({"devices": {"nims_dir": " "}}, "devices.nims_dir"),
        ({"version": 2}, "version"),
    ],
)
def test_bad_values_are_named(doc, key):
    refused(doc, key)


@pytest.mark.parametrize(
    ("port", "why"),
    [
        ("", "unknown port"),
        ("   ", "unknown port"),
        ("tcp://localhost:4001", "no 'tcp://' handler"),
        ("bogus://x", "no 'bogus://' handler"),
        ("socket://localhost", "unknown port"),  # no port number
        ("/dev/ttyUSB0\n", "control"),
    ],
)
def test_unknown_port(port, why):
    refused({"devices": {"port": port}}, "devices.port", why)


def test_known_ports():
    for port in ("/dev/ttyUSB0", "COM3", "socket://10.0.0.2:4001", "rfc2217://h:2217", "loop://"):
        assert load_config({"devices": {"port": port}}).port == port


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"transect": {"spacing_m": "2"}}, "transect.spacing_m"),
        ({"transect": {"spacing_m": True}}, "transect.spacing_m"),
        ({"transect": {"positions_m": [0.0, "2"]}}, "transect.positions_m[1]"),
        ({"transect": {"positions_m": 3.0}}, "transect.positions_m"),
        ({"profile": {"pings": True}}, "profile.pings"),
        ({"profile": {"pings": 5.0}}, "profile.pings"),
        ({"profile": {"pings": "5"}}, "profile.pings"),
        ({"profile": {"enabled": 1}}, "profile.enabled"),
        ({"scan": {"enabled": "yes"}}, "scan.enabled"),
        ({"sonar": {"gain_db": 12.5}}, "sonar.gain_db"),
        ({"sonar": {"range_m": True}}, "sonar.range_m"),
        ({"mount": {"roll_deg": "1"}}, "mount.roll_deg"),
        ({"devices": {"port": 4001}}, "devices.port"),
        ({"transect": 5}, "transect"),
        ({"water": {"temperature_c": float("nan")}}, "water.temperature_c"),
    ],
)
def test_wrong_types_are_named(doc, key):
    refused(doc, key, "must be")


def test_positions_and_transect_both():
    refused({"transect": {"positions_m": [0.0, 1.0], "spacing_m": 1.0}},
            "transect.positions_m", "not both")  # fmt: skip


def test_two_water_values_and_two_arcs():
    refused({"water": {"sound_speed_m_s": 1480.0, "temperature_c": 10.0}}, "water.temperature_c")
    refused({"scan": {"arc_deg": [-3, 3, 3], "angles_deg": [0]}}, "scan.arc_deg", "not both")


def test_missing_file_and_bad_toml(tmp_path):
    missing = tmp_path / "nope.toml"
    msg = refused(missing, "config", "no such file")
    assert str(missing) in msg
    bad = write(tmp_path, "[transect]\nstart_m = 0.0\nspacing_m = = 2\n", "bad.toml")
    with pytest.raises(FormatError) as info:
        load_config(bad)
    assert str(bad) in str(info.value) and "line 3" in str(info.value)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"[devices]\nport = '\xe9'\n")
    with pytest.raises(FormatError, match="UTF-8"):
        load_config(latin)
    with pytest.raises(InputError, match="cannot read"):
        load_config(tmp_path)  # a folder


# -- the flags ---------------------------------------------------------------------------


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_plan_arguments(p)
    return p.parse_args(list(argv))


def test_flags_default_to_none():
    args = vars(parse())
    assert args and all(v is None for v in args.values())
    assert plan_from_args(parse(), DEFAULT_PLAN) is DEFAULT_PLAN


def test_every_flag():
    plan = plan_from_args(parse(
        "--start", "1", "--stop", "9", "--spacing", "4", "--pings", "2", "--gain", "30",
        "--pulse", "60", "--absorption", "0.3", "--range", "40", "--points", "252",
        "--frequency", "850", "--sound-speed", "1470", "--mount-offset", "0.1", "0", "-0.1",
        "--mount-rpy", "1", "2", "3", "--shallow-z", "0.2", "--max-payload-z", "2",
        "--clearance", "0.3", "--no-scan", "--scan-range", "20", "--scan-angles", "-9", "9", "3",
        "--scan-z", "0.6", "--pings-per-angle", "2", "--scans", "2", "--checkpoint-every", "3",
        "--port", "loop://", "--nims-dir", "nims",
    ), DEFAULT_PLAN)  # fmt: skip
    assert plan.positions_m == (1.0, 5.0, 9.0) and plan.pings == 2
    assert plan.settings == SonarSettings(start_gain_db=30, pulse_us=60, absorption_db_m=0.3,
                                          data_points=252, frequency_khz=850)  # fmt: skip
    assert plan.range_m == 40 and plan.sound_speed_m_s == 1470.0
    assert plan.mount == Mount((0.1, 0.0, -0.1), 1.0, 2.0, 3.0)
    assert (plan.shallow_z_m, plan.max_payload_z_m, plan.clearance_m) == (0.2, 2.0, 0.3)
    assert plan.scan is False and plan.scan_range_m == 20
    assert plan.scan_angles_deg == (-9, -6, -3, 0, 3, 6, 9) and plan.scan_payload_z_m == 0.6
    assert (plan.pings_per_angle, plan.scans, plan.checkpoint_every) == (2, 2, 3)
    assert (plan.port, plan.nims_dir) == ("loop://", "nims")
    assert plan_from_args(parse("--length", "4", "--spacing", "2"), DEFAULT_PLAN).positions_m == (
        0.0, 2.0, 4.0,
    )  # fmt: skip
    assert plan_from_args(parse("--positions", "0,2,4.5"), DEFAULT_PLAN).positions_m == (
        0.0, 2.0, 4.5,
    )  # fmt: skip


def test_flags_override_the_file(tmp_path):
    cfg = write(tmp_path, FULL)
    plan = plan_from_args(parse("--config", str(cfg)), DEFAULT_PLAN)
    assert plan == load_config(cfg)
    plan = plan_from_args(
        parse("--config", str(cfg), "--pings", "3", "--gain", "5", "--sound-speed", "1490",
              "--mount-rpy", "0", "0", "0", "--range", "auto"), DEFAULT_PLAN,
    )  # fmt: skip
    assert plan.pings == 3 and plan.settings.start_gain_db == 5
    assert plan.settings.pulse_us == 150  # from the file
    assert (plan.sound_speed_m_s, plan.water_temp_c) == (1490.0, None)  # the flag replaces
    assert plan.mount == Mount((0.1, -0.2, 0.3))
    assert plan.range_m is None
    # positions in the file, a transect on the command line: the flags win
    cfg2 = write(tmp_path, "[transect]\npositions_m = [0.0, 3.0, 6.0]\n", "p.toml")
    stretched = plan_from_args(parse("--config", str(cfg2), "--stop", "9"), DEFAULT_PLAN)
    assert stretched.positions_m == (0.0, 3.0, 6.0, 9.0)
    assert plan_from_args(parse("--config", str(cfg), "--positions", "1,2"),
                          DEFAULT_PLAN).positions_m == (1.0, 2.0)  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "key"),
    [
        (["--spacing", "-2"], "--spacing"),
        (["--gain", "99"], "--gain"),
        (["--pulse", "0"], "--pulse"),
        (["--port", "nope://x"], "--port"),
        (["--port", ""], "--port"),
        (["--positions", "0,2", "--spacing", "1"], "--positions"),
        (["--positions", "2,1"], "--positions"),
        (["--mount-offset", "0", "0", "7"], "--mount-offset"),
        (["--mount-rpy", "0", "200", "0"], "--mount-rpy"),
        (["--scan-angles", "-45", "45", "4"], "--scan-angles"),
        (["--scan-angles", "45", "-45", "3"], "--scan-angles"),
        (["--sound-speed", "1480", "--water-temp", "10"], "--water-temp"),
        (["--max-payload-z", "0.01"], "--max-payload-z"),
        (["--checkpoint-every", "0"], "--checkpoint-every"),
    ],
)
def test_bad_flags_are_named(argv, key, capsys):
    try:
        args = parse(*argv)
    except SystemExit as exc:  # out of the flag's range: refused when parsed, named
        assert exc.code == 2
        assert f"argument {key}: " in capsys.readouterr().err
        return
    with pytest.raises(InputError) as info:
        plan_from_args(args, DEFAULT_PLAN)
    assert info.value.argument == key, str(info.value)


def test_bad_file_refused_through_plan_from_args(tmp_path):
    cfg = write(tmp_path, "[transect]\nspacing_m = -1.0\n")
    with pytest.raises(InputError) as info:
        plan_from_args(parse("--config", str(cfg), "--pings", "3"), DEFAULT_PLAN)
    assert info.value.argument == "transect.spacing_m"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[transect]\nspacing_m = -2.0\n", "transect.spacing_m"),
        ("[sonar]\ngain_db = 12\ncolour = 'red'\n", "sonar.colour"),
        ("[devices]\nport = 'tcp://robot:4001'\nnims_dir = '.'\n", "devices.port"),
    ],
)
def test_survey_refuses_a_bad_config_before_anything_moves(tmp_path, text, key):
    cfg = write(tmp_path, text, "bad.toml")
    out = tmp_path / "D"
    r = subprocess.run(
        [sys.executable, "-m", "nimscore", "survey", "--config", str(cfg), "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert key in r.stderr
    assert not (out / "raw.852").exists() and not (out / "depth_profile.csv").exists()
    assert not out.exists()  # nothing written at all


def test_schema_covers_every_plan_field():
    # A field added to SurveyPlan (or SonarSettings / Mount) needs a key here too.
    import dataclasses

    from nimscore.survey.config import SCHEMA

    changes = {change for keys in SCHEMA.values() for _, change in keys.values()}
    plan_fields = {f.name for f in dataclasses.fields(SurveyPlan)} - {"settings", "mount"}
    assert plan_fields <= changes | {"positions_m"}
    per_ping = {"range_m", "train_deg", "sector_width_deg", "step_code"}  # set by the survey
    for cls, prefix in ((SonarSettings, "settings."), (Mount, "mount.")):
        names = {f.name for f in dataclasses.fields(cls)} - (
            per_ping if cls is SonarSettings else set()
        )
        assert {prefix + n for n in names} <= changes, cls


def test_water_in_the_file_replaces_the_base_water(tmp_path):
    base = DEFAULT_PLAN.with_(water_temp_c=10.0)
    plan = load_config({"water": {"sound_speed_m_s": 1490.0}}, base)
    assert (plan.sound_speed_m_s, plan.water_temp_c) == (1490.0, None)
    plan = load_config({"water": {"temperature_c": 4.0}}, base.with_(sound_speed_m_s=1490.0))
    assert (plan.sound_speed_m_s, plan.water_temp_c) == (None, 4.0)
    both = DEFAULT_PLAN.with_(sound_speed_m_s=1490.0, water_temp_c=4.0)
    again = load_config(write_config(tmp_path / "c.toml", both))
    assert (again.sound_speed_m_s, again.water_temp_c) == (1490.0, None)  # the speed is used
