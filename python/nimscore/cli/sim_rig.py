"""``nimscore sim rig``: a rehearsal rig, a simulated NIMS-AQ and 852 over one world.

``nimscore sim rig --nims-dir DIR [--tcp [PORT]]`` starts a simulated NIMS-AQ
answering the file interface in ``DIR`` and a simulated Imagenex 852 whose
echoes come from the same world, seen from wherever the platform truly is
(:class:`nimscore.sim.rig.SimulatedRig` with ``host_devices=False``). When
everything is ready it prints the sonar's URL as the first line of stdout
(just the URL, flushed; a pty path or ``socket://127.0.0.1:PORT``), a human
line on stderr, and runs until SIGINT, SIGTERM or SIGHUP (exit 0) or
``--seconds``. The field command then runs against it with no hardware::

    nimscore sim rig --nims-dir nims-folder --tcp > url.txt &
    nimscore survey --port "$(head -1 url.txt)" --nims-dir nims-folder

``--truth-out FILE`` writes the world's truth as JSON before the URL is
printed (:meth:`nimscore.sim.rig.SimulatedRig.truth_table`): the true bed
depth and sediment every 0.1 m along the transect and the water's true sound
speed, so a test can compare a survey's output with the world.

Bad arguments (a speed outside 0.1..10000, a sound speed outside 1300-1700 m/s, a
port outside 0..65535, a ``--nims-dir`` that is not a folder) exit 2 with a one-line
message (``docs/cli-numbers.md``).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="nimscore")
>>> add_sim_rig_command(parser.add_subparsers(dest="command", required=True))
>>> args = parser.parse_args(["rig", "--nims-dir", "d", "--tcp", "--world", "pool"])
>>> args.tcp, args.world, args.speed, args.world_sound_speed
(0, 'pool', 20.0, 1500.0)
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from pathlib import Path
from typing import Any

from ..devices.base import shielded
from ..devices.nims.protocol import write_atomic
from ..errors import InputError
from ..sound import NOMINAL_SOUND_SPEED
from ._numbers import RUN_SECONDS, SEED, SIM_SPEED, SOUND_SPEED, TCP_PORT
from ._signals import stop_signals

__all__ = ["add_sim_rig_command"]

#: The worlds of :data:`nimscore.sim.rig.WORLDS`, named here so that building the
#: parser does not import the simulators (``for_world`` refuses any other name).
_WORLDS = ("lake", "pool")

log = logging.getLogger("nimscore")


def _check_folder(path: str) -> Path:
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise InputError("--nims-dir", f"{folder} exists and is not a folder")
    return folder


def _sim_rig(args: argparse.Namespace) -> int:
    """Run the rig until a stop signal or ``--seconds``; exit 0 (2 on bad arguments)."""
    folder = _check_folder(args.nims_dir)
    folder.mkdir(parents=True, exist_ok=True)
    from ..sim.rig import SimulatedRig  # the simulators, only when asked for

    rig = SimulatedRig.for_world(
        args.world,
        seed=args.seed,
        speed=args.speed,
        folder=folder,
        world_sound_speed_m_s=args.world_sound_speed,
        head_id=0x11 if args.echo_sounder else 0x10,
        transport="tcp" if args.tcp is not None else "pty",
        tcp_port=args.tcp or 0,
        host_devices=False,
    )
    try:
        # the handlers go in before the URL is out: a stop right after it is clean
        with stop_signals():
            rig.start()
            try:
                _announce(rig, args)
                threading.Event().wait(args.seconds if args.seconds else None)
            finally:
                with shielded():  # a second signal cannot abandon the shutdown
                    rig.stop()
    except KeyboardInterrupt as exc:
        log.info("simulated rig stopped by %s", exc or "SIGINT")
    return 0


def _announce(rig: Any, args: argparse.Namespace) -> None:
    """Write the truth file (if asked), then the URL on stdout and a note on stderr."""
    if args.truth_out:
        table: dict[str, Any] = rig.truth_table(0.1)
        table["world_kind"], table["seed"] = args.world, args.seed
        table["sonar_url"] = rig.sonar_url
        table["nims_dir"] = str(rig.folder)
        write_atomic(args.truth_out, json.dumps(table) + "\n", fsync=False)
    sys.stdout.write(rig.sonar_url + "\n")
    sys.stdout.flush()
    head = "echo sounder 0x11" if rig.head_id == 0x11 else "scanning head 0x10"
    sys.stderr.write(
        f"simulated NIMS-AQ in {rig.folder} ({rig.length_m:g} m x {rig.max_depth_m:g} m), "
        f"852 {head} at {rig.sonar_url}, {rig.world.name} with water at "
        f"{rig.world.sound_speed_m_s:g} m/s, time x{rig.speed:g}; stop with Ctrl-C\n"
    )
    sys.stderr.flush()


def add_sim_rig_command(sim_subparsers: Any) -> None:
    """Add ``rig`` (a simulated NIMS-AQ + 852 over one world) to the ``sim`` sub-commands."""
    p = sim_subparsers.add_parser(
        "rig",
        help="a simulated NIMS-AQ (motion files in a folder) and 852 over one world",
        description="Start a simulated NIMS-AQ answering the file interface in --nims-dir "
        "and a simulated Imagenex 852 whose echoes come from the same world at the "
        "platform's true pose; print the sonar's URL (first line of stdout) and run until "
        "stopped (SIGINT/SIGTERM/SIGHUP: exit 0) or --seconds. Then: nimscore survey "
        "--port URL --nims-dir DIR.",
    )
    p.add_argument("--nims-dir", required=True, help="folder of the motion files (created)")
    p.add_argument(
        "--tcp",
        type=TCP_PORT,
        nargs="?",
        const=0,
        default=None,
        help="serve the sonar on TCP (this port; none: any free port) instead of a pty",
    )
    p.add_argument("--echo-sounder", action="store_true", help="head id 0x11 instead of 0x10")
    p.add_argument(
        "--world",
        choices=_WORLDS,
        default="lake",
        help="lake: 70 m transect down to 6 m; pool: 5 m down to 1.2 m",
    )
    p.add_argument(
        "--world-sound-speed",
        type=SOUND_SPEED,
        default=NOMINAL_SOUND_SPEED,
        metavar="C",
        help="the water's true sound speed, m/s (the head assumes 1500)",
    )
    p.add_argument(
        "--speed", type=SIM_SPEED, default=20.0, help="simulated seconds per wall second"
    )
    p.add_argument("--seed", type=SEED, default=0, help="seed of the world and the echo noise")
    p.add_argument(
        "--seconds", type=RUN_SECONDS, default=0.0, help="stop after this long (0: never)"
    )
    p.add_argument(
        "--truth-out",
        default=None,
        metavar="FILE",
        help="write the world's truth as JSON (depth every 0.1 m, sound speed)",
    )
    p.set_defaults(func=_sim_rig)
