"""The argparse ``type=`` of every numeric option: each option's rule, declared once.

A :class:`Number` turns the option's text into an ``int`` or a ``float`` and refuses,
at parse time, text that is not a number, NaN and infinities, values outside the
option's range, values not among its choices or not a multiple of its step, and
values the library's own validator refuses (``check``: the limits of
:class:`~nimscore.devices.sonar852.SonarSettings`, for one). A refusal is an
:class:`argparse.ArgumentTypeError`, so ``nimscore`` exits 2 with one line,
``nimscore CMD: error: argument --x: must be ...`` (:class:`~._common.OneLineParser`).

:meth:`Number.accepts` says whether a parsed value keeps the rule, and
:meth:`Number.describe` states it (``--help`` shows it after the option's help),
so the tests can check every option's values against its declared rule.

The shared rules (:data:`SOUND_SPEED`, :data:`WATER_TEMP`, :data:`SEED`,
:data:`TCP_PORT`, :data:`TIMEOUT`, :data:`RUN_SECONDS`) are the library's limits
where it has them (:func:`nimscore.sound.range_scale`: 1300..1700 m/s;
:func:`nimscore.sound.fresh_water_sound_speed`: 0..95 degC); the caps of the others
(a timeout of at most an hour, a simulator's run of at most a week) are sane bounds.

Examples
--------
>>> gain = Number(int, 0, 40, unit="dB")
>>> gain("12"), gain.describe()
(12, 'an integer in 0..40 dB')
>>> try:
...     Number(float, 0, 1)("nan")
... except argparse.ArgumentTypeError as exc:
...     print(exc)
must be a finite number in 0..1, got 'nan'
>>> TCP_PORT.accepts(70000), AutoOr(Number(int, choices=(5, 10)))("auto")
(False, 'auto')
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any

from ..devices.sonar852.codec import RANGES_M
from ..errors import NimscoreError
from ..sound import fresh_water_sound_speed, range_scale

__all__ = [
    "GAIN",
    "PULSE",
    "RANGE_SETTING",
    "RUN_SECONDS",
    "SEED",
    "SIM_SPEED",
    "SOUND_SPEED",
    "TCP_PORT",
    "TIMEOUT",
    "WATER_TEMP",
    "AutoOr",
    "Number",
    "NumberList",
    "ValueRule",
    "settings_check",
]


class ValueRule:
    """An argparse ``type=`` that states its rule: ``describe()`` and ``accepts(value)``."""

    def __call__(self, text: str) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - abstract
        """The rule in words, e.g. ``an integer in 0..40 dB``."""
        raise NotImplementedError

    def accepts(self, value: Any) -> bool:  # pragma: no cover - abstract
        """Whether a parsed ``value`` keeps the rule."""
        raise NotImplementedError


def _fmt(v: float) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


class Number(ValueRule):
    """An ``int`` or finite ``float`` within ``[lo, hi]`` (``lo_open``: ``> lo``).

    Parameters
    ----------
    kind : type
        ``int`` or ``float``.
    lo, hi : float, optional
        The bounds (None: that side is open-ended; a float is always finite).
    lo_open : bool
        ``lo`` itself is refused (``> lo``).
    unit : str
        Said after the range (``m/s``).
    choices : sequence of int, optional
        The only values accepted.
    multiple_of : int, optional
        The value must be a multiple of it (an ``int``).
    check : callable, optional
        The library's validator, called with the value once it is finite; an
        :class:`~nimscore.errors.NimscoreError` it raises is the refusal, its message
        kept (it names the library's argument); a ``ValueError`` or an arithmetic error
        is a refusal in this rule's words. The range is checked after it.
    note : str
        Said after the rule (``0: never``).
    """

    def __init__(
        self,
        kind: type,
        lo: float | None = None,
        hi: float | None = None,
        *,
        lo_open: bool = False,
        unit: str = "",
        choices: Sequence[int] | None = None,
        multiple_of: int | None = None,
        check: Callable[[Any], object] | None = None,
        note: str = "",
    ) -> None:
        if kind not in (int, float):
            raise TypeError(f"kind must be int or float, got {kind!r}")
        self.kind = kind
        self.lo, self.hi, self.lo_open = lo, hi, lo_open
        self.unit = unit
        self.choices = tuple(choices) if choices is not None else None
        self.multiple_of = multiple_of
        self.check = check
        self.note = note
        self.__name__ = "integer" if kind is int else "number"  # argparse's name for it

    def describe(self) -> str:
        """The rule in words.

        Examples
        --------
        >>> Number(float, 0, 3600, lo_open=True, unit="s").describe()
        'a finite number > 0 and <= 3600 s'
        """
        what = "an integer" if self.kind is int else "a finite number"
        unit = f" {self.unit}" if self.unit else ""
        if self.choices is not None:
            text = f"one of {', '.join(map(str, self.choices))}{unit}"
        elif self.lo is not None and self.hi is not None and not self.lo_open:
            text = f"{what} in {_fmt(self.lo)}..{_fmt(self.hi)}{unit}"
        else:
            parts = []
            if self.lo is not None:
                parts.append(f"{'>' if self.lo_open else '>='} {_fmt(self.lo)}")
            if self.hi is not None:
                parts.append(f"<= {_fmt(self.hi)}")
            text = f"{what} {' and '.join(parts)}{unit}" if parts else what
        if self.multiple_of is not None:
            text += f", a multiple of {self.multiple_of}"
        if self.note:
            text += f" ({self.note})"
        return text

    def _convert(self, text: str) -> int | float:
        try:
            return int(text) if self.kind is int else float(text)
        except (ValueError, TypeError, OverflowError):
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}") from None

    def _in_range(self, v: float) -> bool:
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return self.hi is None or v <= self.hi

    def _kept(self, v: int | float) -> bool:
        if not self._in_range(v):
            return False
        if self.choices is not None and v not in self.choices:
            return False
        return self.multiple_of is None or v % self.multiple_of == 0

    def __call__(self, text: str) -> int | float:
        v = self._convert(text)
        refused = f"must be {self.describe()}, got {text!r}"
        if not math.isfinite(v) or abs(v) > 2**64:  # (huge ints: not through the check)
            raise argparse.ArgumentTypeError(refused)
        if self.check is not None:
            try:
                self.check(v)
            except NimscoreError as exc:  # the library's refusal, in its words
                raise argparse.ArgumentTypeError(str(exc)) from None
            except (ValueError, TypeError, OverflowError, ArithmeticError):
                raise argparse.ArgumentTypeError(refused) from None
        if not self._kept(v):
            raise argparse.ArgumentTypeError(refused)
        return v

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` is of the kind and keeps the range, choices, step and check."""
        if isinstance(value, bool) or not isinstance(value, self.kind):
            return False
        if not self._kept(value):
            return False
        if self.check is not None:
            try:
                self.check(value)
            except (NimscoreError, ValueError, TypeError, ArithmeticError):
                return False
        return True

    def __repr__(self) -> str:
        return f"Number({self.describe()!r})"


class AutoOr(ValueRule):
    """``auto`` or a value of ``number`` (``--range auto``)."""

    def __init__(self, number: Number, word: str = "auto") -> None:
        self.number, self.word = number, word
        self.__name__ = f"{word} or {number.__name__}"

    def describe(self) -> str:
        """``auto or`` the number's rule."""
        return f"{self.word} or {self.number.describe()}"

    def __call__(self, text: str) -> int | float | str:
        if text == self.word:
            return text
        try:
            return self.number(text)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}") from None

    def accepts(self, value: Any) -> bool:
        """``auto`` or a value the number accepts."""
        return value == self.word or self.number.accepts(value)


class NumberList(ValueRule):
    """Comma-separated values of ``number`` (``--positions 0,2,4.5``), as a tuple."""

    def __init__(self, number: Number) -> None:
        self.number = number
        self.__name__ = "list"

    def describe(self) -> str:
        """The rule of each value."""
        return f"comma-separated, each {self.number.describe()}"

    def __call__(self, text: str) -> tuple[int | float, ...]:
        values = []
        for item in text.split(","):
            if item.strip():
                try:
                    values.append(self.number(item.strip()))
                except argparse.ArgumentTypeError as exc:
                    raise argparse.ArgumentTypeError(f"each value {exc}") from None
        return tuple(values)

    def accepts(self, value: Any) -> bool:
        """A tuple of values the number accepts."""
        return isinstance(value, tuple) and all(self.number.accepts(v) for v in value)


def settings_check(field: str) -> Callable[[Any], object]:
    """The 852's own check of one switch-command field
    (:class:`~nimscore.devices.sonar852.SonarSettings`), for ``Number(check=...)``.

    Examples
    --------
    >>> settings_check("pulse_us")(253)
    Traceback (most recent call last):
    ...
    nimscore.errors.InputError: pulse_us: 253 us would send the byte 0xFD
    """

    def check(value: Any) -> object:
        from ..devices.sonar852.protocol import SonarSettings

        return SonarSettings(**{field: value})

    return check


#: A sound speed, m/s: the range :func:`nimscore.sound.range_scale` takes.
SOUND_SPEED = Number(float, 1300.0, 1700.0, unit="m/s", check=range_scale)
#: A fresh-water temperature, degC: the range of Marczak (1997),
#: :func:`nimscore.sound.fresh_water_sound_speed`.
WATER_TEMP = Number(float, 0.0, 95.0, unit="degC", check=fresh_water_sound_speed)
#: A random seed: what NumPy's generators take, kept to 32 bits.
SEED = Number(int, 0, 2**32 - 1)
#: A TCP port to serve on (0: any free one).
TCP_PORT = Number(int, 0, 65535, note="0: any free port")
#: A timeout per attempt or reply, s: > 0 and at most an hour.
TIMEOUT = Number(float, 0.0, 3600.0, lo_open=True, unit="s")
#: How long a simulator runs, s (0: until stopped), at most a week.
RUN_SECONDS = Number(float, 0.0, 7 * 86400.0, unit="s", note="0: until stopped")
#: How fast a simulation runs: simulated seconds per wall second, 0.1..10000 (slower,
#: the simulated 852's delays, 1 / speed each, overflow ``time.sleep``: 1e-300 did).
SIM_SPEED = Number(float, 0.1, 10000.0)
#: A range setting of the 852, m (the 852's own check,
#: :class:`~nimscore.devices.sonar852.SonarSettings`).
RANGE_SETTING = Number(int, choices=RANGES_M, unit="m", check=settings_check("range_m"))
#: A start gain of the 852, dB.
GAIN = Number(int, 0, 40, unit="dB", check=settings_check("start_gain_db"))
#: A pulse length of the 852, us (253 would send the terminator byte 0xFD).
PULSE = Number(int, 1, 255, unit="us", note="not 253", check=settings_check("pulse_us"))
