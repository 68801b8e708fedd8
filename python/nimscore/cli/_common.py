"""What every ``nimscore`` command shares: ``-v``, ``--log-file``, defaults in ``--help``.

:func:`add_common_options` walks a built parser's sub-commands (however deep) and
gives each the shared options and the :class:`DefaultsFormatter`, so the modules
that create the sub-commands need not know about them. The sub-commands' copies
default to :data:`argparse.SUPPRESS`: left out after the sub-command, they do not
clobber what was given before it (``nimscore -v survey`` and ``nimscore survey -v``
are the same).

Examples
--------
>>> p = argparse.ArgumentParser(prog="demo")
>>> add_common_options(p, top=True)
>>> sub = p.add_subparsers(dest="command")
>>> _ = sub.add_parser("run").add_argument("--n", type=int, default=3, help="count")
>>> add_common_options(p)
>>> p.parse_args(["run", "-v"]).verbose, p.parse_args(["-v", "run"]).verbose
(True, True)
>>> p.parse_args(["run"]).verbose, p.parse_args(["run"]).log_file
(False, None)
>>> "(default: 3)" in sub.choices["run"].format_help()
True
"""

from __future__ import annotations

import argparse
import datetime
import errno
import logging
import os
from collections.abc import Iterator
from typing import NoReturn

from ._numbers import ValueRule

__all__ = [
    "DefaultsFormatter",
    "IsoUtcFormatter",
    "LogFileHandler",
    "OneLineParser",
    "add_common_options",
    "subparsers",
]


def _shown(default: object) -> bool:
    """Whether ``(default: X)`` says anything: not for None, False (a flag) or SUPPRESS."""
    return default is not None and default is not False and default != argparse.SUPPRESS


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``(default: X)`` after each option's help, unless the default is None or False
    (a flag left out; such help texts state their own default) or the help already
    says ``default``."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if not _shown(action.default) or "default" in (action.help or "").lower():
            text = action.help
        else:
            text = super()._get_help_string(action)
        if isinstance(action.type, ValueRule) and text != argparse.SUPPRESS:
            rule = action.type.describe().replace("%", "%%")
            text = f"{text} [{rule}]" if text else f"[{rule}]"
        return text


class OneLineParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose usage errors are one line on stderr,
    ``nimscore CMD: error: MESSAGE (see nimscore CMD --help)``, exit 2 (the usage
    block argparse prints first is left out: ``--help`` shows it).

    Its sub-command parsers are of this class too (``add_subparsers`` makes them of
    the class of the parser).

    Examples
    --------
    >>> import contextlib, io
    >>> p = OneLineParser(prog="demo")
    >>> _ = p.add_argument("--n", type=int)
    >>> err = io.StringIO()
    >>> with contextlib.redirect_stderr(err):
    ...     try:
    ...         p.parse_args(["--n", "x"])
    ...     except SystemExit as exc:
    ...         print(exc.code)
    2
    >>> err.getvalue()
    "demo: error: argument --n: invalid int value: 'x' (see demo --help)\\n"
    """

    def error(self, message: str) -> NoReturn:
        """Write ``PROG: error: MESSAGE`` as one line and exit 2."""
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


class IsoUtcFormatter(logging.Formatter):
    """Log lines stamped with ISO 8601 UTC time to the millisecond."""

    def formatTime(self, record: logging.LogRecord, datefmt: str | None = None) -> str:  # noqa: N802
        t = datetime.datetime.fromtimestamp(record.created, tz=datetime.timezone.utc)
        return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


class LogFileHandler(logging.FileHandler):
    """The ``--log-file`` handler: a file that fails to take a line (a full disk,
    ``/dev/full``) stops being written and is remembered, instead of logging's
    traceback on stderr for every line.

    :attr:`error` holds the first failure's message (``None`` while all is well);
    the command line reports it once, as one line, and exits 2.
    """

    def __init__(self, filename: str) -> None:
        # A FIFO with no reader would block the open until one comes: opened
        # non-blocking first, it fails at once (ENXIO) and is refused. Devices
        # (/dev/null, /dev/stderr) stay allowed: a log may go anywhere that takes it.
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NONBLOCK | os.O_CLOEXEC
        try:
            os.close(os.open(filename, flags, 0o666))
        except OSError as exc:
            if exc.errno == errno.ENXIO:
                from .._files import display_name
                from ..errors import InputError

                raise InputError(
                    "--log-file", f"{display_name(filename)}: a FIFO (named pipe) with no reader"
                ) from exc
            raise
        super().__init__(filename, encoding="utf-8")
        self.error: str | None = None

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802
        """Remember the first failure and stop writing to the file."""
        import sys

        exc = sys.exc_info()[1]
        if self.error is None:
            self.error = str(exc.strerror if isinstance(exc, OSError) and exc.strerror else exc)
        self._drop_stream()

    def _drop_stream(self) -> None:
        stream, self.stream = self.stream, None  # type: ignore[assignment]
        if stream is not None:
            try:
                stream.close()
            except (OSError, ValueError):
                pass

    def emit(self, record: logging.LogRecord) -> None:
        """Write ``record`` unless the file has already failed."""
        if self.error is None:
            super().emit(record)

    def close(self) -> None:
        """Flush and close; a failure of the last flush is remembered, not raised."""
        try:
            super().close()
        except OSError as exc:
            if self.error is None:
                self.error = exc.strerror or str(exc)
            self._drop_stream()
            logging.Handler.close(self)


def subparsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """Every sub-command parser under ``parser``, depth first, each once."""
    seen: set[int] = set()

    def walk(p: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
        for action in p._actions:  # argparse keeps its sub-commands only here
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    if id(child) not in seen:  # aliases share a parser
                        seen.add(id(child))
                        yield child
                        yield from walk(child)

    return walk(parser)


def _add(p: argparse.ArgumentParser, default_verbose: object, default_log: object) -> None:
    if "--verbose" not in p._option_string_actions:
        p.add_argument(
            "-v", "--verbose", action="store_true", default=default_verbose,
            help="log progress (INFO) to stderr",
        )  # fmt: skip
    if "--log-file" not in p._option_string_actions:
        p.add_argument(
            "--log-file", metavar="PATH", default=default_log,
            help="also log to this file, with ISO 8601 UTC timestamps (appended)",
        )  # fmt: skip


def add_common_options(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    """``top``: add ``-v``/``--log-file`` to ``parser`` itself (call before adding the
    sub-commands). Otherwise: add them (suppressed defaults) and the defaults
    formatter to every sub-command already added (call after)."""
    parser.formatter_class = DefaultsFormatter
    if top:
        _add(parser, False, None)
        return
    for p in [parser, *subparsers(parser)]:
        p.formatter_class = DefaultsFormatter
        if p is not parser:
            _add(p, argparse.SUPPRESS, argparse.SUPPRESS)
        for action in p._actions:  # an option without help shows its default too
            d = action.default
            if action.help is None and action.option_strings and _shown(d):
                action.help = "default: %(default)s"
