"""Stop signals for the long-running commands: SIGTERM and SIGHUP are treated like SIGINT.

A systemd stop or ``timeout`` sends SIGTERM, a dropped SSH session SIGHUP, Ctrl-C
SIGINT. Python only turns SIGINT into an exception (:class:`KeyboardInterrupt`);
the other two would kill the process on the spot, with a pump relay on or a
record half-written. :func:`stop_signals` installs one handler for all three
that raises :class:`Interrupted` (a :class:`KeyboardInterrupt`), so every
``except KeyboardInterrupt`` and ``finally`` of the command runs as for Ctrl-C,
and restores the previous handlers afterwards.

Inside a :class:`~nimscore.devices.base.shielded` block (the relay's switch-off,
one record being written) the handler does not raise: the first signal is
held and raised when the block ends, so a second signal cannot abandon the
switch-off either.

Exit codes follow the shell's 128 + signal number: 130 for SIGINT, 143 for
SIGTERM, 129 for SIGHUP (:func:`exit_code`). A simulator stopped by any of the
three exits 0: being stopped is how it ends.

Examples
--------
>>> import os
>>> with stop_signals():
...     try:
...         os.kill(os.getpid(), signal.SIGTERM)
...         for _ in range(1000):  # the handler runs between bytecodes
...             pass
...     except Interrupted as exc:
...         print(exc, exit_code(exc))
SIGTERM 143
"""

from __future__ import annotations

import contextlib
import functools
import logging
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

from ..devices.base import defer_interrupt

__all__ = [
    "STOP_SIGNALS",
    "Interrupted",
    "exit_code",
    "long_running",
    "stop_signals",
    "until_stopped",
]

log = logging.getLogger("nimscore")

#: The signals that stop a long-running command: Ctrl-C, a stop, a hang-up.
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived; ``signum`` says which.

    A :class:`KeyboardInterrupt`, so code written for Ctrl-C handles SIGTERM
    and SIGHUP the same way.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def exit_code(exc: BaseException) -> int:
    """128 + the signal number of an :class:`Interrupted`; 130 for another interruption.

    Examples
    --------
    >>> exit_code(Interrupted(signal.SIGHUP)), exit_code(KeyboardInterrupt())
    (129, 130)
    """
    if isinstance(exc, Interrupted):
        return 128 + int(exc.signum)
    return 128 + int(signal.SIGINT)


def _raise(signum: int, frame: FrameType | None) -> None:
    exc = Interrupted(signum)
    if defer_interrupt(exc):
        log.warning("%s received; stopping once the current step is done", exc)
        return
    raise exc


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted`.

    The previous handlers are restored on the way out. Outside the main
    thread (where Python cannot set handlers) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[signal.Signals, Any] = {}
    try:
        for sig in STOP_SIGNALS:
            previous[sig] = signal.signal(sig, _raise)
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def long_running(func: Callable[..., int]) -> Callable[..., int]:
    """A command that stops cleanly on SIGINT, SIGTERM or SIGHUP.

    The command runs under :func:`stop_signals`; an interruption that reaches
    it is logged and becomes the exit code (:func:`exit_code`) after every
    ``finally`` of the command has run.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> int:
        try:
            with stop_signals():
                return func(*args, **kwargs)
        except KeyboardInterrupt as exc:
            log.error("interrupted (%s); everything written so far is kept", exc or "SIGINT")
            return exit_code(exc)

    return wrapper


def until_stopped(seconds: float | None) -> None:
    """Wait ``seconds`` (None: forever) or until a stop signal, whichever is first.

    For the simulators: a stop signal ends the wait normally.
    """
    stop = threading.Event()
    try:
        with stop_signals():
            stop.wait(seconds)
    except KeyboardInterrupt as exc:
        log.info("stopped by %s", exc or "SIGINT")
