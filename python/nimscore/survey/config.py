"""The field configuration file: a :class:`~nimscore.survey.plan.SurveyPlan` as TOML.

``nimscore survey --config field.toml`` reads a file of this shape (every table and
every key is optional; what is left out keeps the default plan's value, and
command-line flags override the file). The complete example is ``docs/field.toml``;
``docs/field-config.md`` lists every key with its unit and default.

.. code-block:: toml

    version = 1                 # the schema version (optional; only 1 exists)

    [transect]                  # start_m/stop_m/spacing_m OR positions_m, not both
    start_m = 0.0
    stop_m = 70.0
    spacing_m = 2.0
    # positions_m = [0.0, 2.0, 4.5]

    [profile]
    enabled = true              # measure the depth profile
    pings = 5                   # per direction per position
    first_guess_m = 1.0         # expected depth at the first position

    [sonar]
    range_m = "auto"            # or 5, 10, 20, 30, 40, 50
    gain_db = 12                # start gain, 0..40
    pulse_us = 100              # 1..255, not 253
    absorption_db_m = 0.2
    data_points = 500           # 252 or 500
    frequency_khz = 675         # 675 or 850
    switch_delay_ms = 0

    [water]                     # sound_speed_m_s OR temperature_c, not both
    temperature_c = 14.0

    [mount]
    offset_m = [0.0, 0.0, 0.0]  # x along, y across, z up, metres
    roll_deg = 0.0
    pitch_deg = 0.0
    yaw_deg = 0.0

    [payload]
    shallow_z_m = 0.1
    clearance_m = 0.4
    max_z_m = 3.0

    [scan]
    enabled = true
    arc_deg = [-45, 45, 3]      # start, stop, step; or angles_deg = [-45, -42, ...]
    range_m = 10
    payload_z_m = 0.3
    pings_per_angle = 1
    repeats = 1
    checkpoint_every = 5

    [sediment]                  # extra down pings for the bed's reflection coefficient
    pings = 5                   # per position (0: none)
    range_m = "auto"            # or 5, 10, 20, 30, 40, 50 (fix it for a site calibration)
    gain_db = "sonar"           # or 0..40 (the sonar's gain_db when "sonar")

    [devices]                   # both left out: the simulators
    port = "/dev/ttyUSB0"       # a device path or a pyserial URL (socket://host:port)
    nims_dir = "/mnt/nims"

Reading checks everything before anything moves (no port is opened): an unknown
key or table, a value of the wrong type (``bool`` is not a number, a string is
not a number, a float is not an integer) or out of range is an
:class:`~nimscore.errors.InputError` whose ``argument`` is the key's path, e.g.
``transect.spacing_m``. A file that is not TOML is a
:class:`~nimscore.errors.FormatError` naming the file and the line.

Examples
--------
>>> plan = load_config({"transect": {"stop_m": 10.0, "spacing_m": 5.0}, "profile": {"pings": 3}})
>>> plan.positions_m, plan.pings
((0.0, 5.0, 10.0), 3)
>>> try:
...     load_config({"transect": {"spacing": 5.0}})
... except InputError as exc:
...     print(exc)
transect.spacing: unknown key (known: positions_m, spacing_m, start_m, stop_m)
>>> print(config_text(SurveyPlan.transect(0.0, 4.0, 2.0)).splitlines()[3:7])
['[transect]', 'start_m = 0.0', 'stop_m = 4.0', 'spacing_m = 2.0']
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .._files import display_name, open_regular, write_atomic
from ..errors import FormatError, InputError, InputTypeError, NimscoreError
from .plan import SurveyPlan

__all__ = [
    "DEFAULT_PLAN",
    "SCHEMA",
    "ConfigFileError",
    "apply_changes",
    "check_port",
    "config_text",
    "load_config",
    "write_config",
]

SCHEMA_VERSION = 1

#: The plan a configuration changes when no other is given: the seed's 70 m transect.
DEFAULT_PLAN = SurveyPlan.transect(0.0, 70.0, 2.0)

# Kinds of value a key takes.
_FLOAT, _INT, _BOOL, _STR, _FLOATS, _INTS, _RANGE, _GAIN = (
    "a number",
    "an integer",
    "true or false",
    "a string",
    "a list of numbers",
    "a list of integers",
    '"auto" or an integer',
    '"sonar" or an integer',
)

#: Table -> key -> (kind of value, the change it makes: a plan field, ``settings.X``
#: or ``mount.X``, or a transect part ``start_m``/``stop_m``/``spacing_m``).
SCHEMA: dict[str, dict[str, tuple[str, str]]] = {
    "transect": {
        "start_m": (_FLOAT, "start_m"),
        "stop_m": (_FLOAT, "stop_m"),
        "spacing_m": (_FLOAT, "spacing_m"),
        "positions_m": (_FLOATS, "positions_m"),
    },
    "profile": {
        "enabled": (_BOOL, "profile"),
        "pings": (_INT, "pings"),
        "first_guess_m": (_FLOAT, "first_guess_m"),
    },
    "sonar": {
        "range_m": (_RANGE, "range_m"),
        "gain_db": (_INT, "settings.start_gain_db"),
        "pulse_us": (_INT, "settings.pulse_us"),
        "absorption_db_m": (_FLOAT, "settings.absorption_db_m"),
        "data_points": (_INT, "settings.data_points"),
        "frequency_khz": (_INT, "settings.frequency_khz"),
        "switch_delay_ms": (_INT, "settings.switch_delay_ms"),
    },
    "water": {
        "sound_speed_m_s": (_FLOAT, "sound_speed_m_s"),
        "temperature_c": (_FLOAT, "water_temp_c"),
    },
    "mount": {
        "offset_m": (_FLOATS, "mount.offset_m"),
        "roll_deg": (_FLOAT, "mount.roll_deg"),
        "pitch_deg": (_FLOAT, "mount.pitch_deg"),
        "yaw_deg": (_FLOAT, "mount.yaw_deg"),
    },
    "payload": {
        "shallow_z_m": (_FLOAT, "shallow_z_m"),
        "clearance_m": (_FLOAT, "clearance_m"),
        "max_z_m": (_FLOAT, "max_payload_z_m"),
    },
    "scan": {
        "enabled": (_BOOL, "scan"),
        "angles_deg": (_INTS, "scan_angles_deg"),
        "arc_deg": (_INTS, "scan_angles_deg"),
        "range_m": (_INT, "scan_range_m"),
        "payload_z_m": (_FLOAT, "scan_payload_z_m"),
        "pings_per_angle": (_INT, "pings_per_angle"),
        "repeats": (_INT, "scans"),
        "checkpoint_every": (_INT, "checkpoint_every"),
    },
    "sediment": {
        "pings": (_INT, "sediment_pings"),
        "range_m": (_RANGE, "sediment_range_m"),
        "gain_db": (_GAIN, "sediment_gain_db"),
    },
    "devices": {
        "port": (_STR, "port"),
        "nims_dir": (_STR, "nims_dir"),
    },
}

_TRANSECT = ("start_m", "stop_m", "spacing_m")

#: Change (or the argument a plan's check names) -> key path in the file.
_KEY_OF: dict[str, str] = {change: f"{table}.{key}"
                           for table, keys in SCHEMA.items()
                           for key, (_, change) in keys.items()}  # fmt: skip
_KEY_OF.update({
    "scan_angles_deg": "scan.angles_deg",
    # what SonarSettings and Mount name in their own checks
    **{k.removeprefix("settings."): v for k, v in _KEY_OF.items() if k.startswith("settings.")},
})  # fmt: skip


def config_key(argument: str) -> str:
    """The file's key path of a change or a plan check's argument (``mount.offset_m[1]`` too)."""
    base, bracket, rest = argument.partition("[")
    return _KEY_OF.get(base, base) + bracket + rest


# -- checking ----------------------------------------------------------------------------


#: pyserial's network handlers: their address is ``host:port``.
_NETWORK_SCHEMES = ("socket", "rfc2217")


def _check_host_port(name: str, value: str, scheme: str) -> None:
    """A ``socket://``/``rfc2217://`` URL names a host and a port number 1..65535
    (pyserial's own check fails with a TypeError or a KeyError that say nothing)."""
    import urllib.parse

    url = urllib.parse.urlsplit(value)
    try:
        number = url.port
    except ValueError:  # not a number, or out of range
        number = None
    if not url.hostname or number is None or not 1 <= number <= 65535:
        raise InputError(
            name,
            f"unknown port {value!r}: {scheme}:// needs host:port with a port number "
            "1..65535 (socket://robot:4001)",
        )


def check_port(name: str, value: object) -> str:
    """``value`` if it names a serial port: a device path, or a URL pyserial knows.

    "Unknown" means: not a string, empty or blank, with a control character, or a
    ``scheme://`` URL whose scheme pyserial's :func:`serial.serial_for_url` has no
    handler for, or whose address that handler refuses (``socket://`` without a
    port number, say). Nothing is opened.

    Examples
    --------
    >>> check_port("port", "socket://localhost:4001")
    'socket://localhost:4001'
    >>> try:
    ...     check_port("devices.port", "tcp://localhost:4001")
    ... except InputError as exc:
    ...     print(exc)
    devices.port: unknown port 'tcp://localhost:4001': pyserial has no 'tcp://' handler
    """
    if not isinstance(value, str):
        raise InputError(name, f"must be a string, got {type(value).__name__}")
    if not value.strip():
        raise InputError(name, "unknown port '': give a device path or a serial URL")
    if value != value.strip() or any(ord(c) < 32 or ord(c) == 127 for c in value):
        raise InputError(name, f"unknown port {value!r}: blank or control characters")
    if "://" not in value:
        return value  # /dev/ttyUSB0, COM3, a pty: whether it exists is for the open
    import serial

    scheme = value.split("://", 1)[0].lower()
    if scheme in _NETWORK_SCHEMES:
        _check_host_port(name, value, scheme)
    try:
        port = serial.serial_for_url(value, do_not_open=True)
    except ValueError:
        raise InputError(
            name, f"unknown port {value!r}: pyserial has no '{scheme}://' handler"
        ) from None
    except Exception as exc:  # a handler's own complaint
        raise InputError(name, f"unknown port {value!r}: {exc}") from None
    from_url = getattr(port, "from_url", None)
    if callable(from_url) and scheme not in ("spy", "hwgrep", "alt"):
        try:
            from_url(value)
        except Exception as exc:  # e.g. SerialException: expected host:port
            raise InputError(name, f"unknown port {value!r}: {exc}") from None
    return value


def _typed(key: str, value: object, kind: str) -> Any:
    """``value`` checked to be of ``kind`` (numbers as float, lists as tuples)."""

    def number(v: object) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    def wrong() -> InputError:
        return InputError(key, f"must be {kind}, got {type(value).__name__} {value!r}")

    if kind == _FLOAT:
        if not number(value):
            raise wrong()
        v = float(value)  # type: ignore[arg-type]
        if not math.isfinite(v):
            raise InputError(key, f"must be finite, got {value!r}")
        return v
    if kind == _INT:
        if not isinstance(value, int) or isinstance(value, bool):
            raise wrong()
        return value
    if kind == _BOOL:
        if not isinstance(value, bool):
            raise wrong()
        return value
    if kind == _STR:
        if not isinstance(value, str):
            raise wrong()
        return value
    if kind == _RANGE:
        if value == "auto":
            return None
        if not isinstance(value, int) or isinstance(value, bool):
            raise wrong()
        return value
    if kind == _GAIN:
        if value == "sonar":
            return None
        if not isinstance(value, int) or isinstance(value, bool):
            raise wrong()
        return value
    if kind in (_FLOATS, _INTS):
        if not isinstance(value, (list, tuple)):
            raise wrong()
        item = _FLOAT if kind == _FLOATS else _INT
        return tuple(_typed(f"{key}[{i}]", v, item) for i, v in enumerate(value))
    raise AssertionError(kind)  # pragma: no cover


def arc(name: str, start_stop_step: tuple[int, ...]) -> tuple[int, ...]:
    """Train angles ``start, start + step, ... <= stop`` from ``(start, stop, step)``.

    >>> arc("scan.arc_deg", (-6, 6, 3))
    (-6, -3, 0, 3, 6)
    """
    if len(start_stop_step) != 3:
        raise InputError(name, f"needs 3 integers (start, stop, step), got {start_stop_step!r}")
    start, stop, step = start_stop_step
    if step <= 0:
        raise InputError(name, f"step must be > 0, got {step}")
    if stop < start:
        raise InputError(name, f"stop must be >= start ({start}), got {stop}")
    return tuple(range(start, stop + 1, step))


def changes_from_mapping(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The changes a parsed configuration makes (checked for keys and types only)."""
    if not isinstance(doc, Mapping):
        raise InputError("config", f"must be a table, got {type(doc).__name__}")
    changes: dict[str, Any] = {}
    for table, body in doc.items():
        if table == "version":
            if body != SCHEMA_VERSION or isinstance(body, bool):
                raise InputError("version", f"must be {SCHEMA_VERSION}, got {body!r}")
            continue
        if table not in SCHEMA:
            known = ", ".join(["version", *SCHEMA])
            raise InputError(str(table), f"unknown table (known: {known})")
        if not isinstance(body, Mapping):
            raise InputError(table, f"must be a table ([{table}]), got {type(body).__name__}")
        for key, value in body.items():
            path = f"{table}.{key}"
            if key not in SCHEMA[table]:
                known = ", ".join(sorted(SCHEMA[table]))
                raise InputError(path, f"unknown key (known: {known})")
            kind, change = SCHEMA[table][key]
            v = _typed(path, value, kind)
            if key == "arc_deg":
                if "angles_deg" in body:
                    raise InputError(path, "give scan.arc_deg or scan.angles_deg, not both")
                v = arc(path, v)
            changes[change] = v
    transect = doc.get("transect", {})
    if "positions_m" in transect and any(k in transect for k in _TRANSECT):
        raise InputError(
            "transect.positions_m",
            "give positions_m or start_m/stop_m/spacing_m, not both",
        )
    water = doc.get("water", {})
    if "sound_speed_m_s" in water and "temperature_c" in water:
        raise InputError("water.temperature_c", "give sound_speed_m_s or temperature_c, not both")
    if "sound_speed_m_s" in changes:  # the file's one replaces the base's other
        changes["water_temp_c"] = None
    elif "water_temp_c" in changes:
        changes["sound_speed_m_s"] = None
    return changes


class ConfigFileError(InputError):
    """A key of a configuration file has a bad value; the message names the file.

    ``argument`` is the key path (``sonar.gain_db``), ``path`` the file.

    Examples
    --------
    >>> print(ConfigFileError("day1/config.toml", "sonar.gain_db", "must be 0..40, got 99"))
    day1/config.toml: sonar.gain_db: must be 0..40, got 99
    """

    def __init__(self, path: str, argument: str, message: str) -> None:
        self.path = path
        self.argument = argument
        super(InputError, self).__init__(f"{path}: {argument}: {message}")


def _message(exc: NimscoreError) -> str:
    text = str(exc)
    prefix = f"{getattr(exc, 'argument', '')}: "
    return text.removeprefix(prefix)


def apply_changes(
    base: SurveyPlan, changes: Mapping[str, Any], name: Callable[[str], str] = config_key
) -> SurveyPlan:
    """``base`` with ``changes`` made and everything checked again.

    ``changes`` maps plan fields (``pings``), ``settings.X`` and ``mount.X`` fields,
    and the transect parts ``start_m``/``stop_m``/``spacing_m`` (missing ones taken
    from ``base``'s positions) or ``positions_m``, to new values. An error names
    the argument as ``name`` spells it (the file's key path by default; the command
    line passes its flags).
    """
    try:
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        settings = {k.removeprefix("settings."): v for k, v in changes.items()
                    if k.startswith("settings.")}  # fmt: skip
        if settings:
            fields["settings"] = dataclasses.replace(base.settings, **settings)
        mount = {k.removeprefix("mount."): v for k, v in changes.items()
                 if k.startswith("mount.")}  # fmt: skip
        if mount:
            fields["mount"] = dataclasses.replace(base.mount, **mount)
        for k, v in changes.items():
            if k in fields and k != "positions_m":
                if k == "port" and v is not None:
                    check_port(k, v)
                if k == "nims_dir" and v is not None and not str(v).strip():
                    raise InputError(k, "must be a folder, got an empty string")
                fields[k] = v
        parts = [k for k in _TRANSECT if k in changes]
        if "positions_m" in changes:
            if parts:
                raise InputError(
                    "positions_m", f"give the positions or {', '.join(parts)}, not both"
                )
            fields["positions_m"] = changes["positions_m"]
        elif parts:
            p = base.positions_m
            start = changes.get("start_m", p[0])
            stop = changes.get("stop_m", p[-1])
            spacing = changes.get("spacing_m", round(p[1] - p[0], 9) if len(p) > 1 else 1.0)
            del fields["positions_m"]
            return SurveyPlan.transect(start, stop, spacing, **fields)
        return SurveyPlan(**fields)
    except (InputError, InputTypeError) as exc:
        raise InputError(name(exc.argument), _message(exc)) from None


# -- reading -----------------------------------------------------------------------------


def _toml_loads(text: str) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        try:
            import tomli as tomllib  # type: ignore[import-not-found, unused-ignore]
        except ModuleNotFoundError:
            raise NimscoreError(
                "reading a configuration file needs Python >= 3.11 (tomllib) or tomli"
            ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(f"not TOML: {exc}") from None


#: Largest configuration file :func:`read_config` reads (1 MiB; a real one is ~2 kB).
MAX_CONFIG_BYTES = 1 << 20


def read_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The parsed TOML of ``path``: a missing or unreadable file, or one that is not a
    regular file (a FIFO, a device: refused before any read), is an InputError
    (argument ``config``); bad TOML, or more than :data:`MAX_CONFIG_BYTES`, a
    FormatError naming the file (and the line)."""
    p = Path(path)
    name = display_name(p)
    try:
        with open_regular(p, "config") as f:  # a FIFO or device: refused, not waited on
            data = f.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise InputError("config", f"{name}: no such file") from None
    except OSError as exc:
        raise InputError("config", f"{name}: cannot read ({exc.strerror or exc})") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise FormatError(
            f"{name}: larger than {MAX_CONFIG_BYTES} bytes "
            "(nimscore.survey.config.MAX_CONFIG_BYTES); not a configuration file"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{name}: not UTF-8 text (byte {exc.start})") from None
    try:
        return _toml_loads(text)
    except FormatError as exc:
        raise FormatError(f"{name}: {exc}") from None


def load_config(
    source: str | os.PathLike[str] | Mapping[str, Any], base: SurveyPlan | None = None
) -> SurveyPlan:
    """The plan a configuration file (or its parsed mapping) describes.

    What the file leaves out keeps ``base``'s value (default :data:`DEFAULT_PLAN`).
    Raises InputError naming the key path for an unknown key or a bad value, and
    FormatError for a file that is not TOML; nothing is opened but the file.
    """
    if isinstance(source, Mapping):
        return apply_changes(base or DEFAULT_PLAN, changes_from_mapping(source))
    doc = read_config(source)
    try:
        return apply_changes(base or DEFAULT_PLAN, changes_from_mapping(doc))
    except InputError as exc:  # the file first: a folder's config.toml, or the one given
        raise ConfigFileError(os.fspath(source), exc.argument, _message(exc)) from None


# -- writing -----------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        escapes = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n",
                   "\f": "\\f", "\r": "\\r"}  # fmt: skip
        out = []
        for c in v:
            if c in escapes:
                out.append(escapes[c])
            elif ord(c) < 32 or ord(c) == 127:
                out.append(f"\\u{ord(c):04x}")
            else:
                out.append(c)
        return '"' + "".join(out) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {type(v).__name__}")  # pragma: no cover


def plan_tables(plan: SurveyPlan) -> dict[str, dict[str, Any]]:
    """The configuration of ``plan`` as tables of plain values (what :func:`write_config`
    writes; loading it with the default base gives ``plan`` back)."""
    p = plan.positions_m
    transect: dict[str, Any] = {"positions_m": list(p)}
    if len(p) > 1:
        spacing = round(p[1] - p[0], 9)
        try:
            same = SurveyPlan.transect(p[0], p[-1], spacing).positions_m == p
        except InputError:
            same = False
        if same:
            transect = {"start_m": p[0], "stop_m": p[-1], "spacing_m": spacing}
    a = plan.scan_angles_deg
    steps = {b - x for x, b in itertools.pairwise(a)}
    scan_angles: dict[str, Any] = (
        {"arc_deg": [a[0], a[-1], steps.pop()]}
        if len(steps) == 1 and min(steps) > 0
        else {"angles_deg": list(a)}
    )
    s, m = plan.settings, plan.mount
    water: dict[str, Any] = {}
    if plan.sound_speed_m_s is not None:
        water["sound_speed_m_s"] = float(plan.sound_speed_m_s)
    elif plan.water_temp_c is not None:  # (a given sound speed wins over a temperature)
        water["temperature_c"] = float(plan.water_temp_c)
    devices = {k: v for k, v in (("port", plan.port), ("nims_dir", plan.nims_dir)) if v}
    return {
        "transect": transect,
        "profile": {
            "enabled": plan.profile,
            "pings": plan.pings,
            "first_guess_m": float(plan.first_guess_m),
        },
        "sonar": {
            "range_m": "auto" if plan.range_m is None else plan.range_m,
            "gain_db": s.start_gain_db,
            "pulse_us": s.pulse_us,
            "absorption_db_m": float(s.absorption_db_m),
            "data_points": s.data_points,
            "frequency_khz": s.frequency_khz,
            "switch_delay_ms": s.switch_delay_ms,
        },
        "water": water,
        "mount": {
            "offset_m": [float(v) for v in m.offset_m],
            "roll_deg": float(m.roll_deg),
            "pitch_deg": float(m.pitch_deg),
            "yaw_deg": float(m.yaw_deg),
        },
        "payload": {
            "shallow_z_m": float(plan.shallow_z_m),
            "clearance_m": float(plan.clearance_m),
            "max_z_m": float(plan.max_payload_z_m),
        },
        "scan": {
            "enabled": plan.scan,
            **scan_angles,
            "range_m": plan.scan_range_m,
            "payload_z_m": float(plan.scan_payload_z_m),
            "pings_per_angle": plan.pings_per_angle,
            "repeats": plan.scans,
            "checkpoint_every": plan.checkpoint_every,
        },
        "sediment": {
            "pings": plan.sediment_pings,
            "range_m": "auto" if plan.sediment_range_m is None else plan.sediment_range_m,
            "gain_db": "sonar" if plan.sediment_gain_db is None else plan.sediment_gain_db,
        },
        "devices": devices,
    }


def config_text(plan: SurveyPlan) -> str:
    """``plan`` as the text of a configuration file."""
    lines = [
        "# nimscore field configuration: the effective survey plan (docs/field-config.md)",
        f"version = {SCHEMA_VERSION}",
    ]
    empty = {
        "water": "# no sound speed or temperature: 1500 m/s assumed, with a warning",
        "devices": "# no port or NIMS folder: the simulators",
    }
    for table, body in plan_tables(plan).items():
        lines += ["", f"[{table}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()] or [empty[table]]
    return "\n".join(lines) + "\n"


def write_config(path: str | os.PathLike[str], plan: SurveyPlan) -> Path:
    """Write ``plan`` as a TOML configuration file (``load_config`` gives it back).

    The SonarSettings fields a survey sets per ping (its range, train, sector and
    step) are not written, nor a water temperature beside a given sound speed (the
    speed is what the survey uses). Returns the path.
    """
    p = Path(path)
    write_atomic(p, config_text(plan).encode("utf-8"))  # refuses a symlink or device
    return p
