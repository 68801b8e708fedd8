"""The survey plan's command-line flags, and the plan they make (with ``--config``).

:func:`add_plan_arguments` adds the flags that describe a survey; every flag
defaults to None, so :func:`plan_from_args` can tell a flag given on the command
line from one left out. The plan is built in three layers, each overriding the one
before: the base plan, then the ``--config`` file (:mod:`nimscore.survey.config`),
then the flags given. The help text of each flag states the default it falls back
to (the base plan's, :data:`~nimscore.survey.config.DEFAULT_PLAN`).

An error names what was given, before anything is opened: a flag's value outside
its range is refused when parsed (``argument --spacing: must be ...``, each flag's
rule in :mod:`nimscore.cli._numbers` terms, ``docs/cli-numbers.md``); what only the
plan can judge (positions not increasing, a step not a multiple of 3, the file's
values) is an :class:`~nimscore.errors.InputError` naming the flag (``--positions``)
or the file's key path (``transect.spacing_m``).

Examples
--------
>>> import argparse
>>> p = argparse.ArgumentParser()
>>> add_plan_arguments(p)
>>> plan = plan_from_args(p.parse_args(["--spacing", "10", "--pings", "3"]),
...                       SurveyPlan.transect(0.0, 70.0, 2.0))
>>> plan.positions_m, plan.pings
((0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0), 3)
>>> plan = plan_from_args(p.parse_args(["--positions", "0,2,4.5", "--range", "auto",
...                                     "--mount-rpy", "0", "10", "0"]), plan)
>>> plan.positions_m, plan.range_m, plan.mount.pitch_deg
((0.0, 2.0, 4.5), None, 10.0)
"""

from __future__ import annotations

import argparse
from typing import Any

from ..devices.sonar852.codec import DATA_POINTS, FREQUENCIES_KHZ, RANGES_M
from ..errors import InputError
from ..survey.config import DEFAULT_PLAN, apply_changes, arc, config_key, load_config
from ..survey.plan import SurveyPlan
from ._numbers import (
    GAIN,
    PULSE,
    SOUND_SPEED,
    WATER_TEMP,
    AutoOr,
    Number,
    NumberList,
    settings_check,
)

__all__ = ["add_plan_arguments", "plan_from_args"]

#: Change (see :func:`~nimscore.survey.config.apply_changes`) -> the flag that makes it.
FLAG_OF = {
    "start_m": "--start",
    "stop_m": "--stop",
    "spacing_m": "--spacing",
    "positions_m": "--positions",
    "pings": "--pings",
    "sound_speed_m_s": "--sound-speed",
    "water_temp_c": "--water-temp",
    "scan": "--no-scan",
    "port": "--port",
    "nims_dir": "--nims-dir",
    "start_gain_db": "--gain",
    "settings.start_gain_db": "--gain",
    "pulse_us": "--pulse",
    "settings.pulse_us": "--pulse",
    "range_m": "--range",
    "data_points": "--points",
    "settings.data_points": "--points",
    "frequency_khz": "--frequency",
    "settings.frequency_khz": "--frequency",
    "absorption_db_m": "--absorption",
    "settings.absorption_db_m": "--absorption",
    "mount.offset_m": "--mount-offset",
    "mount.roll_deg": "--mount-rpy",
    "mount.pitch_deg": "--mount-rpy",
    "mount.yaw_deg": "--mount-rpy",
    "shallow_z_m": "--shallow-z",
    "max_payload_z_m": "--max-payload-z",
    "clearance_m": "--clearance",
    "scan_range_m": "--scan-range",
    "scan_angles_deg": "--scan-angles",
    "scan_payload_z_m": "--scan-z",
    "pings_per_angle": "--pings-per-angle",
    "scans": "--scans",
    "checkpoint_every": "--checkpoint-every",
    "sediment_pings": "--sediment-pings",
    "sediment_range_m": "--sediment-range",
    "sediment_gain_db": "--sediment-gain",
}


#: ``--start``, ``--stop`` and each of ``--positions``: a position along the cable, m.
POSITION = Number(float, -10_000.0, 10_000.0, unit="m")
#: ``--spacing``: 1 mm to 10 km (finer, 20 km / spacing overflows before the plan
#: can refuse more than 100000 positions).
SPACING = Number(float, 0.001, 10_000.0, unit="m")
#: ``--range`` and ``--sediment-range``: ``auto`` or a range setting.
RANGE = AutoOr(Number(int, choices=RANGES_M, unit="m"))
#: ``--absorption``: sent as hundredths of a dB/m; 2.53 would send the terminator byte.
ABSORPTION = Number(float, 0.0, 2.55, unit="dB/m", note="steps of 0.01, not 2.53",
                    check=settings_check("absorption_db_m"))  # fmt: skip
#: ``--mount-offset``: each of x, y, z, m (:class:`~nimscore.survey.plan.Mount`'s range).
OFFSET = Number(float, -5.0, 5.0, unit="m")
#: ``--mount-rpy``: each of roll, pitch, yaw, deg.
ANGLE = Number(float, -180.0, 180.0, unit="deg")
#: ``--shallow-z``, ``--clearance``, ``--max-payload-z``: > 0, at most 100 m.
DEPTH = Number(float, 0.0, 100.0, lo_open=True, unit="m")
#: ``--scan-z``: the payload's depth during the scan (the plan's 0..100 m).
SCAN_Z = Number(float, 0.0, 100.0, unit="m")
#: ``--scan-angles``: each of start, stop, step (the 852's train angles).
TRAIN = Number(int, -210, 210, unit="deg")


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    """Add the plan's flags to ``p`` (all default to None: not given)."""
    d = DEFAULT_PLAN
    s, m = d.settings, d.mount
    a = d.scan_angles_deg
    p.add_argument(
        "--config",
        help="field configuration file (TOML, docs/field-config.md); the flags given override it",
    )
    g = p.add_argument_group("transect (flags override the --config file)")
    g.add_argument(
        "--start", type=POSITION, help=f"first position, m (default {d.positions_m[0]:g})"
    )
    g.add_argument(
        "--stop",
        "--length",
        dest="stop",
        type=POSITION,
        help=f"last position, m (default {d.positions_m[-1]:g})",
    )
    g.add_argument(
        "--spacing",
        type=SPACING,
        help=f"spacing, m (default {d.positions_m[1] - d.positions_m[0]:g})",
    )
    g.add_argument(
        "--positions",
        type=NumberList(POSITION),
        metavar="X,X,...",
        help="explicit positions, m, e.g. 0,2,4.5 (instead of start/stop/spacing)",
    )
    g = p.add_argument_group("sonar")
    g.add_argument(
        "--pings",
        type=Number(int, 1, 1000),
        help=f"pings per direction per position (default {d.pings})",
    )
    g.add_argument(
        "--range",
        type=RANGE,
        metavar="auto|" + "|".join(map(str, RANGES_M)),
        help="range setting of the depth profile, m (default auto: the smallest "
        "that holds the expected range)",
    )
    g.add_argument("--gain", type=GAIN, help=f"start gain, dB, 0..40 (default {s.start_gain_db})")
    g.add_argument("--pulse", type=PULSE, help=f"pulse length, us, 1..255 (default {s.pulse_us})")
    g.add_argument(
        "--absorption", type=ABSORPTION, help=f"absorption, dB/m (default {s.absorption_db_m:g})"
    )
    g.add_argument(
        "--points",
        type=int,
        choices=sorted(DATA_POINTS),
        help=f"data points per ping (default {s.data_points})",
    )
    g.add_argument(
        "--frequency",
        type=int,
        choices=sorted(FREQUENCIES_KHZ),
        help=f"frequency, kHz (default {s.frequency_khz})",
    )
    g = p.add_argument_group("water (give one)")
    g.add_argument(
        "--sound-speed",
        type=SOUND_SPEED,
        help="water sound speed, m/s (default: from --water-temp, else 1500 with a warning)",
    )
    g.add_argument("--water-temp", type=WATER_TEMP, help="water temperature, degC (fresh water)")
    g = p.add_argument_group("mount and head depth")
    g.add_argument(
        "--mount-offset",
        type=OFFSET,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="sonar head offset from the payload's reference, m (default "
        f"{' '.join(f'{v:g}' for v in m.offset_m)})",
    )
    g.add_argument(
        "--mount-rpy",
        type=ANGLE,
        nargs=3,
        metavar=("ROLL", "PITCH", "YAW"),
        help=f"sonar head roll, pitch, yaw, deg (default {m.roll_deg:g} "
        f"{m.pitch_deg:g} {m.yaw_deg:g})",
    )
    g.add_argument(
        "--shallow-z",
        type=DEPTH,
        help=f"payload depth too shallow for an up range, m (default {d.shallow_z_m:g})",
    )
    g.add_argument(
        "--clearance",
        type=DEPTH,
        help=f"least range clear of the ring-down, m (default {d.clearance_m:g})",
    )
    g.add_argument(
        "--max-payload-z",
        type=DEPTH,
        help=f"deepest payload depth, m (default {d.max_payload_z_m:g})",
    )
    g = p.add_argument_group("scan")
    g.add_argument(
        "--no-scan", action="store_const", const=True, help="depth profile only (default: scan)"
    )
    g.add_argument(
        "--scan-angles",
        type=TRAIN,
        nargs=3,
        metavar=("START", "STOP", "STEP"),
        help=f"train angles, deg, multiples of 3 (default {a[0]} {a[-1]} {a[1] - a[0]})",
    )
    g.add_argument(
        "--scan-range",
        type=int,
        choices=RANGES_M,
        help=f"range setting of the scan, m (default {d.scan_range_m})",
    )
    g.add_argument(
        "--scan-z",
        type=SCAN_Z,
        help=f"payload depth during the scan, m (default {d.scan_payload_z_m:g})",
    )
    g.add_argument(
        "--pings-per-angle",
        type=Number(int, 1, 100),
        help=f"pings at each scan angle (default {d.pings_per_angle})",
    )
    g.add_argument(
        "--scans", type=Number(int, 1, 100), help=f"times the scan is repeated (default {d.scans})"
    )
    g.add_argument(
        "--checkpoint-every",
        type=Number(int, 1, 10_000),
        help=f"save the map every N scan positions (default {d.checkpoint_every})",
    )
    g = p.add_argument_group("sediment")
    g.add_argument(
        "--sediment-pings",
        type=Number(int, 0, 1000),
        help="extra down pings per position for the bed's reflection coefficient "
        f"(0: none; default {d.sediment_pings})",
    )
    g.add_argument(
        "--sediment-range",
        type=RANGE,
        help="range setting of those pings, m, or auto (default auto: the smallest "
        "holding the bed-surface-bed multiple)",
    )
    g.add_argument(
        "--sediment-gain",
        type=GAIN,
        help="start gain of those pings, dB 0..40 (default: the sonar's --gain)",
    )
    g = p.add_argument_group("devices (both: a field run; neither: the simulators)")
    g.add_argument("--port", help="real sonar: serial device or URL (default: simulated)")
    g.add_argument("--nims-dir", help="real NIMS-AQ: folder of its motion files")


def _flag_changes(args: argparse.Namespace) -> dict[str, Any]:
    """The changes the flags given make (None: not given)."""

    def get(name: str) -> Any:
        return getattr(args, name, None)

    changes: dict[str, Any] = {
        "start_m": get("start"),
        "stop_m": get("stop"),
        "spacing_m": get("spacing"),
        "positions_m": get("positions"),
        "pings": get("pings"),
        "settings.start_gain_db": get("gain"),
        "settings.pulse_us": get("pulse"),
        "settings.absorption_db_m": get("absorption"),
        "settings.data_points": get("points"),
        "settings.frequency_khz": get("frequency"),
        "shallow_z_m": get("shallow_z"),
        "clearance_m": get("clearance"),
        "max_payload_z_m": get("max_payload_z"),
        "scan": False if get("no_scan") else None,
        "scan_range_m": get("scan_range"),
        "scan_payload_z_m": get("scan_z"),
        "pings_per_angle": get("pings_per_angle"),
        "scans": get("scans"),
        "checkpoint_every": get("checkpoint_every"),
        "sediment_pings": get("sediment_pings"),
        "sediment_gain_db": get("sediment_gain"),
        "port": get("port"),
        "nims_dir": get("nims_dir"),
    }
    changes = {k: v for k, v in changes.items() if v is not None}
    if (r := get("range")) is not None:
        changes["range_m"] = None if r == "auto" else r
    if (r := get("sediment_range")) is not None:
        changes["sediment_range_m"] = None if r == "auto" else r
    if (offset := get("mount_offset")) is not None:
        changes["mount.offset_m"] = tuple(offset)
    if (rpy := get("mount_rpy")) is not None:
        changes.update(zip(("mount.roll_deg", "mount.pitch_deg", "mount.yaw_deg"), rpy,
                           strict=True))  # fmt: skip
    if (angles := get("scan_angles")) is not None:
        changes["scan_angles_deg"] = arc("--scan-angles", tuple(angles))
    speed, temp = get("sound_speed"), get("water_temp")
    if speed is not None and temp is not None:
        raise InputError("--water-temp", "give --sound-speed or --water-temp, not both")
    if speed is not None:  # a flag for one replaces the file's other
        changes.update(sound_speed_m_s=speed, water_temp_c=None)
    if temp is not None:
        changes.update(sound_speed_m_s=None, water_temp_c=temp)
    return changes


def _flag(argument: str) -> str:
    base = argument.partition("[")[0]
    return FLAG_OF.get(base, FLAG_OF.get(f"settings.{base}", config_key(argument)))


def plan_from_args(args: argparse.Namespace, base: SurveyPlan) -> SurveyPlan:
    """``base``, changed by the ``--config`` file (if given), changed by the flags given.

    Raises :class:`~nimscore.errors.InputError` naming the flag or the file's key
    for a bad value (nothing is opened but the file).
    """
    plan = base
    config = getattr(args, "config", None)
    if config is not None:
        plan = load_config(config, base)
    changes = _flag_changes(args)
    if not changes:
        return plan
    return apply_changes(plan, changes, _flag)
