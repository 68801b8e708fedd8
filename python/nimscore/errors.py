"""One exception tree for nimscore.

Every error that nimscore raises on purpose is a :class:`NimscoreError`. Each
subclass also derives from the builtin exception a caller would expect
(``ValueError``, ``TypeError``, ``TimeoutError``, ``OSError``), so code that only
knows the builtins still catches them.

Examples
--------
>>> import nimscore
>>> try:
...     nimscore.smooth([], lam=20.0)
... except nimscore.errors.InputError as exc:
...     print(exc.argument)
x
"""

from __future__ import annotations

__all__ = [
    "DeviceError",
    "DeviceTimeout",
    "FormatError",
    "InputError",
    "InputTypeError",
    "InternalError",
    "MapFormatError",
    "MissingDependencyError",
    "NimscoreError",
    "ProtocolError",
    "SourceCheckoutError",
    "TruncatedFileError",
]


class NimscoreError(Exception):
    """Base class of every error nimscore raises on purpose."""


class InputError(NimscoreError, ValueError):
    """An argument has a bad value (NaN, empty, out of range, wrong length).

    Parameters
    ----------
    argument : str
        Name of the offending argument, as the caller spelled it.
    message : str
        What is wrong with it.
    """

    def __init__(self, argument: str, message: str) -> None:
        self.argument = argument
        super().__init__(f"{argument}: {message}")


class InputTypeError(NimscoreError, TypeError):
    """An argument has the wrong type, dtype or number of dimensions."""

    def __init__(self, argument: str, message: str) -> None:
        self.argument = argument
        super().__init__(f"{argument}: {message}")


class FormatError(NimscoreError, ValueError):
    """A file does not follow its format (bad magic, bad sizes, bad frame)."""


class TruncatedFileError(FormatError):
    """A file ends in the middle of a record."""


class ProtocolError(NimscoreError, ValueError):
    """A device sent bytes that do not follow its protocol."""


class DeviceError(NimscoreError, OSError):
    """A device or its port failed (vanished, refused, closed)."""


class DeviceTimeout(DeviceError, TimeoutError):
    """A device did not answer before its deadline."""


class MapFormatError(FormatError):
    """A saved occupancy map is corrupt, truncated or of an unknown version."""


class MissingDependencyError(NimscoreError, ImportError):
    """An optional extra that a feature needs is not installed.

    Parameters
    ----------
    package : str
        The package that failed to import (``"xarray"``).
    extra : str
        The nimscore extra that installs it (``"xarray"``); the message names
        ``pip install "nimscore[EXTRA]"``.
    what : str
        The feature that needs it, for the message.

    Examples
    --------
    >>> print(MissingDependencyError("xarray", "xarray", "to_xarray"))
    to_xarray needs xarray, an optional extra: pip install "nimscore[xarray]"
    """

    def __init__(self, package: str, extra: str, what: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f'{what} needs {package}, an optional extra: pip install "nimscore[{extra}]"',
            name=package,
        )


class SourceCheckoutError(NimscoreError, FileNotFoundError):
    """A feature needs the source checkout (tests/, its data) and this is an installed copy.

    ``nimscore evidence`` scores the package on the real recordings vendored in
    ``tests/data/real`` and on the test-side generators; an installed wheel has neither.

    Examples
    --------
    >>> print(SourceCheckoutError("real figures", "/opt/x"))
    real figures: need a source checkout of nimscore (tests/ beside python/); /opt/x is not one
    """

    def __init__(self, what: str, where: str) -> None:
        self.what = what
        self.where = where
        super().__init__(
            f"{what}: need a source checkout of nimscore (tests/ beside python/); "
            f"{where} is not one"
        )


class InternalError(NimscoreError, RuntimeError):
    """A bug inside nimscore (a Rust panic caught at the binding); please report it."""
