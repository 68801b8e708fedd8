"""``nimscore ranges``, ``nimscore sonar ping|record|replay`` and ``nimscore sim sonar``.

``ranges`` / ``sonar replay`` range each ping with the recording's head's definition
of its range unless ``--preset`` says otherwise (:data:`PRESETS`): a scanning head's
range is the first target, what its own profile reports
(:data:`nimscore.SCANNING_HEAD_PARAMS`), an echo sounder's the bed (the robust
defaults); ``sonar ping`` ranges the reply with its head's. They report ranges in
metres at the water's sound speed
``c``: the head's ranges (timed for 1500 m/s) times ``c / 1500``, with ``c``
from ``--sound-speed``, else ``--water-temp`` (Marczak 1997), else the
recording's own header value, else 1500 m/s with a warning
(:func:`nimscore.sound.resolve_sound_speed`). Which ``c`` and why goes to
stderr; stdout keeps its table.

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> add_sonar_commands(parser.add_subparsers(dest="command", required=True))
>>> parser.parse_args(["sonar", "ping", "--port", "loop://", "--range", "5"]).range
5
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from typing import Any, TextIO

from ..devices.base import shielded
from ..errors import NimscoreError
from ..progress import Progress
from ._numbers import (
    GAIN,
    PULSE,
    RANGE_SETTING,
    RUN_SECONDS,
    SEED,
    SOUND_SPEED,
    TCP_PORT,
    TIMEOUT,
    WATER_TEMP,
    Number,
    settings_check,
)
from ._signals import long_running, until_stopped

__all__ = [
    "PRESETS",
    "add_sim_sonar_command",
    "add_sonar_commands",
    "add_sound_speed_args",
    "header_sound_speed",
    "preset_params",
    "recording_sound_speed",
    "sound_speed_note",
]

log = logging.getLogger("nimscore")

#: ``--preset`` of the commands that range a recording (``ranges``, ``sonar replay``,
#: ``echogram``): ``auto`` (the default), the definition of the head that recorded it
#: (:func:`nimscore.echo.head_params`: 0x10, the scanning head, the first target; an
#: echo sounder, the bed); ``default``, the echo sounder's (the robust defaults) on any
#: recording; ``scanning-head``, :data:`nimscore.SCANNING_HEAD_PARAMS` on any recording.
PRESETS = ("auto", "default", "scanning-head")

#: The ``--preset`` help text of those commands.
PRESET_HELP = (
    "robust-mode parameters: auto (default: the recording's head decides; a scanning "
    "head's range is the first target, as its own profile reports it, an echo "
    "sounder's the bed), default (an echo sounder's, on any recording) or scanning-head "
    "(nimscore.SCANNING_HEAD_PARAMS: the first strong echo, on any recording)"
)


def preset_params(rec: Any, preset: str, mode: str, path: Any) -> dict[str, float]:
    """The robust-mode parameters that ``--preset`` gives a recording's pings.

    ``auto``: :func:`nimscore.echo.head_params` of the recording's one head ID (none
    in seed mode, whose parameters are its own); ``scanning-head``:
    :data:`nimscore.SCANNING_HEAD_PARAMS`; ``default``: none (the robust defaults).
    The commands refuse ``scanning-head`` with seed mode themselves, each in its words.

    Raises
    ------
    InputError
        An unknown preset.
    NimscoreError
        ``auto`` in robust mode on a recording whose head changes within the file
        (the message names the file, the heads and the presets that take it).

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace as R
    >>> preset_params(R(head_id=np.array([0x11, 0x11])), "auto", "robust", "a.852")
    {}
    >>> preset_params(R(head_id=np.array([0x10])), "auto", "robust", "b.852")["first_level"]
    90.0
    >>> preset_params(R(head_id=np.array([0x10, 0x11])), "auto", "robust", "c.852")
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    nimscore.errors.NimscoreError: c.852: the head changes within the file (0x10, 0x11): ...
    """
    from ..devices.sonar852.codec import SCANNING_HEAD_ID
    from ..echo import SCANNING_HEAD_PARAMS, head_params
    from ..errors import InputError

    if preset not in PRESETS:
        raise InputError("preset", f"must be one of {', '.join(PRESETS)}, got {preset!r}")
    if preset == "scanning-head":
        return dict(SCANNING_HEAD_PARAMS)
    if preset == "default" or mode != "robust":
        return {}
    heads = sorted({int(h) for h in rec.head_id})
    if len(heads) != 1:
        raise NimscoreError(
            f"{path}: the head changes within the file "
            f"({', '.join(f'0x{h:02X}' for h in heads)}): --preset auto has no one "
            "definition of the range for it; give --preset default (the bed) or "
            "scanning-head (the first target)"
        )
    scanning = heads[0] == SCANNING_HEAD_ID
    log.info(
        "%s: head 0x%02X (%s): %s (--preset auto)",
        path,
        heads[0],
        "scanning head" if scanning else "echo sounder",
        "the first target, nimscore.SCANNING_HEAD_PARAMS" if scanning else "the bed",
    )
    return head_params(heads[0])


def header_sound_speed(rec: Any) -> float | None:
    """The sound speed a recording's headers give, m/s, or None (not recorded).

    The first record's value that is set (bit 15 of bytes 46-47,
    ``Record852.sound_velocity_set``) and plausible (1300-1700 m/s; others are
    logged and skipped); a header that changes within the file is logged and its
    first value used.

    Examples
    --------
    >>> from types import SimpleNamespace as R
    >>> unset, given = R(sound_velocity_m_s=1500.0, sound_velocity_set=False), R(
    ...     sound_velocity_m_s=1460.0, sound_velocity_set=True)
    >>> header_sound_speed(R(records=[unset, given]))
    1460.0
    >>> header_sound_speed(R(records=[unset])) is None
    True
    """
    set_values = [float(r.sound_velocity_m_s) for r in rec.records if r.sound_velocity_set]
    ok = [v for v in set_values if 1300.0 <= v <= 1700.0]
    if len(ok) < len(set_values):
        log.warning(
            "%d record(s) give an implausible sound speed (not 1300-1700 m/s); ignored",
            len(set_values) - len(ok),
        )
    if not ok:
        return None
    if max(ok) - min(ok) > 0.05:
        log.warning(
            "the recording's sound speed changes from %g to %g m/s; using the first, %g m/s",
            min(ok),
            max(ok),
            ok[0],
        )
    return ok[0]


def recording_sound_speed(
    rec: Any,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
) -> tuple[float, str]:
    """The sound speed for a recording's ranges, m/s, and where it came from.

    In the order :func:`nimscore.sound.resolve_sound_speed` takes: the given
    speed, the water temperature, the recording's header
    (:func:`header_sound_speed`), else 1500 m/s with a logged warning.

    Raises
    ------
    InputError
        A speed outside 1300-1700 m/s or a temperature outside 0-95 degC.
    """
    from ..sound import resolve_sound_speed

    return resolve_sound_speed(
        sound_speed_m_s=sound_speed_m_s,
        water_temp_c=water_temp_c,
        header_m_s=header_sound_speed(rec),
    )


def sound_speed_note(what: str, c: float, source: str) -> str:
    """The stderr line that says which sound speed a command used.

    Examples
    --------
    >>> sound_speed_note("nimscore ranges", 1440.0, "given")
    'nimscore ranges: sound speed 1440.00 m/s (given); ranges scaled by 0.960000\\n'
    """
    return f"{what}: sound speed {c:.2f} m/s ({source}); ranges scaled by {c / 1500.0:.6f}\n"


def add_sound_speed_args(p: argparse.ArgumentParser) -> None:
    """Add ``--sound-speed M/S`` and ``--water-temp C`` to a command that reads a recording."""
    p.add_argument(
        "--sound-speed",
        type=SOUND_SPEED,
        default=None,
        metavar="M/S",
        help="the water's sound speed (1300-1700 m/s); ranges are scaled by it / 1500",
    )
    p.add_argument(
        "--water-temp",
        type=WATER_TEMP,
        default=None,
        metavar="C",
        help="water temperature, degC: the sound speed of fresh water at it (Marczak 1997); "
        "without either flag, the recording's header value, else 1500 m/s",
    )


def _write_ranges(
    path: str,
    mode: str,
    csv: bool,
    allow_truncated: bool,
    out: TextIO,
    preset: str = "auto",
    *,
    sound_speed_m_s: float | None = None,
    water_temp_c: float | None = None,
) -> int:
    """The range table of a recording: ``range_m`` and ``device_m`` in metres at ``c``.

    The robust-mode parameters are :func:`preset_params`' (``auto``: the recording's
    head's definition).

    Columns ``ping, time, range_m, confidence, device_m, reason, rejected_m``.
    A ping with no bottom (:attr:`nimscore.echo.PingResult.reason` not empty,
    one of :data:`nimscore.echo.NO_BOTTOM_REASONS`) has ``range_m`` nan and its
    reason; ``rejected_m`` is the candidate it rejected (metres at ``c``, nan
    when none). A ping with a bed has an empty reason.
    """
    from ..echo import EchoProcessor
    from ..io import read_852
    from ..sound import range_scale

    if preset == "scanning-head" and mode != "robust":
        raise NimscoreError("--preset scanning-head is a set of robust-mode parameters")

    rec = read_852(path, allow_truncated=allow_truncated)
    ranges = {float(r) for r in rec.range_m}
    if len(ranges) != 1:
        raise NimscoreError(f"{path}: range setting changes within the file ({sorted(ranges)})")
    params = preset_params(rec, preset, mode, path)
    c, source = recording_sound_speed(rec, sound_speed_m_s, water_temp_c)
    sys.stderr.write(sound_speed_note(f"nimscore ranges: {path}", c, source))
    scale = range_scale(c)
    proc = EchoProcessor(ranges.pop(), rec.n_samples, mode=mode, **params)
    batch = proc.process_batch(rec.echoes, gain_db=rec.start_gain_db)
    sep = "," if csv else "\t"
    header = ["ping", "time", "range_m", "confidence", "device_m", "reason", "rejected_m"]
    out.write(sep.join(header) + "\n")
    found = 0
    why: dict[str, int] = {}
    for i in range(batch.n_pings):
        r = float(batch.range_m[i]) * scale
        dev = float(rec.profile_range_m[i]) * scale
        rej = float(batch.rejected_range_m[i]) * scale
        reason = str(batch.reasons[i])
        found += not math.isnan(r)
        if reason:
            why[reason] = why.get(reason, 0) + 1
        row = [
            str(i),
            str(rec.timestamps[i]),
            "nan" if math.isnan(r) else f"{r:.3f}",
            f"{batch.confidence[i]:.2f}",
            "nan" if math.isnan(dev) else f"{dev:.3f}",
            reason,
            "nan" if math.isnan(rej) else f"{rej:.3f}",
        ]
        out.write(sep.join(row) + "\n")
    log.info(
        "%s: %d pings, %d with a range (%s mode, %.2f m/s); no bottom: %s",
        path,
        batch.n_pings,
        found,
        mode,
        c,
        ", ".join(f"{n} {k}" for k, n in sorted(why.items())) or "none",
    )
    return 0


def _ranges(args: argparse.Namespace) -> int:
    return _write_ranges(
        args.file,
        args.mode,
        args.csv,
        args.allow_truncated,
        sys.stdout,
        args.preset,
        sound_speed_m_s=args.sound_speed,
        water_temp_c=args.water_temp,
    )


def _settings(args: argparse.Namespace):  # -> SonarSettings
    from ..devices.sonar852 import SonarSettings

    return SonarSettings(
        range_m=args.range,
        start_gain_db=args.gain,
        train_deg=args.train,
        pulse_us=args.pulse,
        data_points=args.points,
        frequency_khz=args.frequency,
    )


def _sonar_ping(args: argparse.Namespace) -> int:
    from ..devices.sonar852 import Sonar852
    from ..echo import EchoProcessor

    s = _settings(args)
    with Sonar852(args.port, s, timeout=args.timeout) as sonar:
        r = sonar.ping()
    rng = None
    if len(r.echo):  # the range as the head that replied defines it
        proc = EchoProcessor.for_head(r.head_id, float(s.range_m), len(r.echo))
        rng = proc.process(r.echo, gain_db=float(s.start_gain_db))
    out = sys.stdout
    out.write(f"{r.kind} head={r.head_id:#04x} status={r.status:#04x} ")
    out.write(f"angle={r.head_angle_deg:.2f} range={r.range_m} m ")
    out.write(f"profile={r.profile_range_m:.2f} m samples={r.data_bytes}")
    if rng is not None:
        out.write(f" bottom={rng.range_m:.3f} m confidence={rng.confidence:.2f}")
        if rng.reason:  # no bottom: why, and the candidate it rejected
            out.write(f" no-bottom={rng.reason} rejected={rng.rejected_range_m:.3f} m")
    out.write("\n")
    return 0


@long_running
def _sonar_record(args: argparse.Namespace) -> int:
    """Record ``--count`` pings; a stop signal ends it with every complete ping kept."""
    from ..devices.sonar852 import Sonar852
    from ..io import Writer852

    s = _settings(args)
    progress = Progress(args.count, "recording")
    meta = {
        "start_gain_db": s.start_gain_db,
        "train_angle_deg": s.train_deg,
        "pulse_length_us": s.pulse_us,
        "frequency_khz": s.frequency_khz,
        "sector_width_deg": s.sector_width_deg,
    }
    with Sonar852(args.port, s, timeout=args.timeout) as sonar, Writer852(args.out) as w:
        for i in range(args.count):
            reply = sonar.ping()
            with shielded():  # a stop signal waits for the record to be written
                w.write(reply.raw, settings=meta)
            progress.update(i + 1)
    log.info("wrote %d pings to %s", args.count, args.out)
    return 0


def _sim_sonar(args: argparse.Namespace) -> int:
    from ..sim.sonar852 import SimulatedSonar852

    sim = SimulatedSonar852(
        "tcp" if args.tcp is not None else "pty",
        port=args.tcp or 0,
        head_id=0x11 if args.echo_sounder else 0x10,
        timing=args.timing,
        seed=args.seed,
    )
    with sim:
        sys.stdout.write(sim.url + "\n")
        sys.stdout.flush()
        until_stopped(args.seconds if args.seconds else None)
    return 0


#: ``--train``: the train angle, deg, a multiple of 3.
TRAIN = Number(int, -210, 210, unit="deg", multiple_of=3, check=settings_check("train_deg"))
#: ``--count`` of ``sonar record``: pings, at least one (10**7: 11 days at 10 pings/s).
COUNT = Number(int, 1, 10**7)
#: ``--timing`` of ``sim sonar``: the scale of the realistic delays (0: none).
TIMING = Number(float, 0.0, 100.0)


def _settings_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial URL: /dev/ttyUSB0, a pty, socket://h:p")
    p.add_argument("--range", type=RANGE_SETTING, default=10, help="range setting, m")
    p.add_argument("--gain", type=GAIN, default=12, help="start gain, dB")
    p.add_argument("--train", type=TRAIN, default=0, help="train angle, deg (multiple of 3)")
    p.add_argument("--pulse", type=PULSE, default=100, help="pulse length, us")
    p.add_argument("--points", type=int, default=500, choices=[252, 500])
    p.add_argument("--frequency", type=int, default=675, choices=[675, 850])
    p.add_argument("--timeout", type=TIMEOUT, default=0.5, help="seconds per attempt")


def _replay_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="the .852 file")
    p.add_argument("--mode", choices=["robust", "seed"], default="robust")
    p.add_argument("--preset", choices=PRESETS, default="auto", help=PRESET_HELP)
    p.add_argument("--csv", action="store_true", help="comma-separated instead of tabs")
    p.add_argument("--allow-truncated", action="store_true", help="drop a partial last record")
    add_sound_speed_args(p)


def add_sonar_commands(subparsers: Any) -> None:
    """Add ``ranges FILE.852`` and ``sonar ping|record|replay`` to a CLI's sub-commands."""
    p = subparsers.add_parser("ranges", help="a range per ping of an Imagenex .852 recording")
    _replay_args(p)
    p.set_defaults(func=_ranges)

    sonar = subparsers.add_parser("sonar", help="talk to an Imagenex 852").add_subparsers(
        dest="sonar_command", required=True
    )
    p = sonar.add_parser("ping", help="one ping, decoded, ranged as its head defines it")
    _settings_args(p)
    p.set_defaults(func=_sonar_ping)
    p = sonar.add_parser("record", help="record pings to a .852 file")
    _settings_args(p)
    p.add_argument("--out", required=True, help="the .852 file (appended to)")
    p.add_argument("--count", type=COUNT, required=True, help="number of pings")
    p.set_defaults(func=_sonar_record)
    p = sonar.add_parser("replay", help="a range per ping of a recording")
    _replay_args(p)
    p.set_defaults(func=_ranges)


def add_sim_sonar_command(sim_subparsers: Any) -> None:
    """Add ``sonar`` (a simulated Imagenex 852) to the ``sim`` command's sub-commands."""
    p = sim_subparsers.add_parser("sonar", help="start a simulated Imagenex 852 and print its port")
    p.add_argument(
        "--tcp", type=TCP_PORT, nargs="?", const=0, default=None, help="serve TCP (port)"
    )
    p.add_argument("--echo-sounder", action="store_true", help="head id 0x11 instead of 0x10")
    p.add_argument("--timing", type=TIMING, default=1.0, help="scale of realistic delays")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the simulated echoes")
    p.add_argument(
        "--seconds", type=RUN_SECONDS, default=0.0, help="stop after this long (0: never)"
    )
    p.set_defaults(func=_sim_sonar)
