"""Echograms: many pings as one image, after Figures 6.7 and 6.12 of the thesis.

An echogram puts the pings side by side: time (or position along a transect) on
the horizontal axis, range on the vertical axis increasing downward, echo
intensity as colour, and the bottom found in each ping drawn as a line over it.
The thesis reads sediments from it: line roughness, line thickness and multiple
echoes (§6.2). For a scanning head (a rotating transducer), :meth:`Echogram.polar_image`
bins the pings into the plan-position-indicator (PPI) view instead: head angle x range.

This module is the data (NumPy only); :func:`nimscore.plot.echogram` and
:func:`nimscore.plot.echogram_polar` draw it (matplotlib), and
``nimscore echogram`` (:mod:`nimscore.cli.echogram`) writes the PNG.

Examples
--------
>>> import numpy as np
>>> from nimscore.echogram import Echogram
>>> echoes = np.zeros((4, 100), dtype=np.uint8)
>>> echoes[:, 40:45] = 120
>>> eg = Echogram(echoes, 10.0)
>>> eg.to_image().shape
(100, 4)
>>> eg.n_pings, eg.n_samples, eg.range_m
(4, 100, 10.0)

The head times its samples for 1500 m/s; in slower water its ranges are long,
and ``sound_speed_m_s`` puts the range axis (and every bottom) in true metres:

>>> slow = Echogram(echoes, 10.0, sound_speed_m_s=1440.0)
>>> slow.range_m, slow.range_setting_m, round(float(slow.compute_bottom()[0]), 2)
(9.6, 10.0, 3.84)
"""

from __future__ import annotations

import logging
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np

from . import validate
from .echo import EchoProcessor
from .errors import InputError, InputTypeError
from .sound import NOMINAL_SOUND_SPEED, range_scale

__all__ = ["Echogram"]

log = logging.getLogger("nimscore.echogram")


def _per_ping(x: Any, name: str, n: int, *, allow_nan: bool) -> np.ndarray:
    """``x`` as a read-only float64 array of length ``n`` (:func:`nimscore.validate.array`)."""
    a = validate.array(name, x, np.float64)
    if len(a) != n:
        raise InputError(name, f"must have one value per ping ({n}), got {len(a)}")
    a = a.copy()  # ours to make read-only
    bad = np.isinf(a) if allow_nan else ~np.isfinite(a)
    if np.any(bad):
        what = "infinite values" if allow_nan else "NaN or infinite values"
        raise InputError(name, f"holds {what} (first at ping {int(np.argmax(bad))})")
    a.setflags(write=False)
    return a


class Echogram:
    """Pings of one range setting, as an echogram.

    Parameters
    ----------
    echoes_2d : array_like, shape (n_pings, n_samples)
        One echo per row (``uint8`` as read from a ``.852`` file, or real numbers;
        finite). Sample ``i`` covers ranges ``[i, i + 1) * range_m / n_samples``
        (:attr:`range_m`, the range axis in metres).
    range_m : float or array_like
        The head's range setting in metres, or one per ping (all equal). Like
        every range given here it is as the head reports it, timed for 1500 m/s.
    times : array_like of datetime64, optional
        Time of each ping, as recorded: neither sorted nor required to be monotonic
        (real loggers step backwards), ``NaT`` where unknown (a ``.852`` record whose
        date/time did not parse).
    positions : array_like of float, optional
        Position of each ping along a transect (m), monotonic. The horizontal
        axis of :func:`nimscore.plot.echogram` is `positions` if given, else `times`, else the ping
        number.
    bottom_m : array_like of float, optional
        A bottom range per ping (NaN: none). :meth:`compute_bottom` fills it.
    bottom_confidence : array_like of float, optional
        The confidence of each bottom in [0, 1] (:meth:`compute_bottom` fills it from
        the echo core); :func:`nimscore.plot.echogram` draws low-confidence bottoms
        fainter. Needs `bottom_m`.
    device_bottom_m : array_like of float, optional
        The device's own bottom per ping (the ``.852`` profile range; NaN: none).
    head_angle_deg : array_like of float, optional
        Head angle per ping (a scanning head), for :meth:`polar_image`.
    start_gain_db : array_like of float, optional
        The start gain of each ping (dB, finite), which :meth:`compute_bottom` hands
        the echo core (robust mode: each ping is judged at its own gain).
    sound_speed_m_s : float, optional
        The water's sound speed (1300-1700 m/s), default 1500 m/s, what the head
        assumes: the range axis and the bottoms are then the head's ranges as
        they are. At another speed ``c`` every range of the head (the range
        setting, `bottom_m`, `device_bottom_m`, :meth:`compute_bottom`'s) is
        scaled by ``c / 1500`` (:func:`nimscore.sound.range_scale`) into metres;
        :func:`nimscore.sound.resolve_sound_speed` chooses ``c``.

    Attributes
    ----------
    echoes : numpy.ndarray
        Read-only, shape ``(n_pings, n_samples)``, the dtype given.
    range_m : float
        The range axis in metres: the range setting times :attr:`range_scale`.
    range_setting_m : float
        The head's range setting, as given.
    sound_speed_m_s : float
    range_scale : float
        ``sound_speed_m_s / 1500``, the factor from the head's ranges to metres.
    times, positions, bottom_m, bottom_confidence, device_bottom_m, head_angle_deg, \
start_gain_db : numpy.ndarray or None
        Read-only, one entry per ping; `bottom_m` and `device_bottom_m` in metres
        (scaled by :attr:`range_scale`).

    Raises
    ------
    InputTypeError
        Wrong type, dtype or number of dimensions.
    InputError
        Empty echoes, NaN where not allowed, lengths that do not match the pings,
        a range that is not positive or changes from ping to ping, positions that are
        not monotonic, a confidence outside [0, 1] or without a bottom, a sound
        speed outside 1300-1700 m/s.
    """

    def __init__(
        self,
        echoes_2d: Any,
        range_m: Any,
        *,
        times: Any = None,
        positions: Any = None,
        bottom_m: Any = None,
        bottom_confidence: Any = None,
        device_bottom_m: Any = None,
        head_angle_deg: Any = None,
        start_gain_db: Any = None,
        sound_speed_m_s: float = NOMINAL_SOUND_SPEED,
    ) -> None:
        self.range_scale = range_scale(sound_speed_m_s)
        self.sound_speed_m_s = float(sound_speed_m_s)
        try:
            e = np.asarray(echoes_2d)
        except Exception as exc:
            raise InputTypeError("echoes_2d", f"cannot be read as an array ({exc})") from exc
        if e.dtype.kind not in "iuf":
            raise InputTypeError("echoes_2d", f"must hold real numbers, got dtype {e.dtype}")
        if e.ndim != 2:
            raise InputTypeError(
                "echoes_2d", f"must have 2 dimensions (pings x samples), got {e.ndim}"
            )
        if e.shape[0] < 1 or e.shape[1] < 2:
            raise InputError("echoes_2d", f"needs >= 1 ping of >= 2 samples, got shape {e.shape}")
        if e.dtype.kind == "f" and not np.all(np.isfinite(e)):
            bad = np.argwhere(~np.isfinite(e))[0]
            raise InputError("echoes_2d", f"holds NaN or infinite values (first at ping {bad[0]})")
        self.echoes = np.array(e, copy=True)
        self.echoes.setflags(write=False)
        n = e.shape[0]

        if isinstance(range_m, numbers.Real) and not isinstance(range_m, bool):
            r = float(range_m)
        else:
            ra = _per_ping(range_m, "range_m", n, allow_nan=False)
            if np.any(ra != ra[0]):
                raise InputError(
                    "range_m",
                    f"changes within the pings ({sorted(set(ra.tolist()))}); "
                    "make one echogram per range setting",
                )
            r = float(ra[0])
        self.range_setting_m = validate.positive("range_m", r)
        self.range_m = self.range_setting_m * self.range_scale

        self.times: np.ndarray | None = None
        if times is not None:
            t = np.asarray(times)
            if t.dtype.kind != "M":
                raise InputTypeError("times", f"must be datetime64, got dtype {t.dtype}")
            if t.ndim != 1:
                raise InputTypeError("times", f"must have 1 dimension, got {t.ndim}")
            if len(t) != n:
                raise InputError("times", f"must have one value per ping ({n}), got {len(t)}")
            self.times = t.astype("datetime64[ms]")  # as recorded: NaT kept, nothing sorted
            self.times.setflags(write=False)

        self.positions: np.ndarray | None = None
        if positions is not None:
            p = _per_ping(positions, "positions", n, allow_nan=False)
            d = np.diff(p)
            if not (np.all(d >= 0) or np.all(d <= 0)):
                raise InputError("positions", "must be monotonic (one pass along the transect)")
            self.positions = p

        self.bottom_m = (
            None
            if bottom_m is None
            else self._scaled(_per_ping(bottom_m, "bottom_m", n, allow_nan=True))
        )
        self.bottom_confidence: np.ndarray | None = None
        if bottom_confidence is not None:
            if self.bottom_m is None:
                raise InputError("bottom_confidence", "needs bottom_m")
            c = _per_ping(bottom_confidence, "bottom_confidence", n, allow_nan=True)
            if np.any((c < 0) | (c > 1)):
                raise InputError("bottom_confidence", "must be in [0, 1]")
            self.bottom_confidence = c
        self.device_bottom_m = (
            None
            if device_bottom_m is None
            else self._scaled(_per_ping(device_bottom_m, "device_bottom_m", n, allow_nan=True))
        )
        self.head_angle_deg = (
            None
            if head_angle_deg is None
            else _per_ping(head_angle_deg, "head_angle_deg", n, allow_nan=False)
        )
        self.start_gain_db = (
            None
            if start_gain_db is None
            else _per_ping(start_gain_db, "start_gain_db", n, allow_nan=False)
        )

    def _scaled(self, ranges: np.ndarray) -> np.ndarray:
        """The head's ``ranges`` in metres (read-only; the same array at 1500 m/s)."""
        if self.range_scale == 1.0:
            return ranges
        out = ranges * self.range_scale
        out.setflags(write=False)
        return out

    # -- construction -------------------------------------------------------------------

    @classmethod
    def from_recording(cls, rec: Any, **kwargs: Any) -> Echogram:
        """The echogram of a :class:`nimscore.io.Recording852`.

        Parameters
        ----------
        rec : Recording852
            Its echoes, range setting, timestamps, profile range (as the device
            bottom), head angles and start gains are used.
        **kwargs
            Override or add constructor arguments (e.g. ``positions``, or
            ``sound_speed_m_s``: the recording's header value is not used unless
            given, see :func:`nimscore.sound.resolve_sound_speed`).

        Returns
        -------
        Echogram

        Raises
        ------
        InputTypeError
            If `rec` lacks the attributes of a recording.
        InputError
            If the range setting changes within the recording.
        """
        try:
            args = {
                "times": rec.timestamps,
                "device_bottom_m": rec.profile_range_m,
                "head_angle_deg": rec.head_angle_deg,
                "start_gain_db": rec.start_gain_db,
            }
            echoes, range_m = rec.echoes, rec.range_m
        except AttributeError as exc:
            raise InputTypeError("rec", f"is not a Recording852 ({exc})") from exc
        args.update(kwargs)
        return cls(echoes, range_m, **args)

    @classmethod
    def from_pings(cls, pings: Iterable[Any], range_m: Any, **kwargs: Any) -> Echogram:
        """The echogram of separate pings.

        Parameters
        ----------
        pings : iterable
            Echoes, each a 1-D array (or an object with an ``echo`` attribute, as
            a ``Sonar852.ping()`` reply), all of the same length.
        range_m : float or array_like
            As in the constructor.
        **kwargs
            Other constructor arguments.

        Returns
        -------
        Echogram
        """
        if isinstance(pings, (str, bytes)) or not isinstance(pings, Iterable):
            raise InputTypeError("pings", f"must be an iterable of echoes, got {type(pings)}")
        rows: list[np.ndarray] = []
        for i, p in enumerate(pings):
            a = np.asarray(getattr(p, "echo", p))
            if a.ndim != 1:
                raise InputTypeError("pings", f"ping {i} must have 1 dimension, got {a.ndim}")
            if rows and len(a) != len(rows[0]):
                raise InputError(
                    "pings", f"ping {i} has {len(a)} samples, ping 0 has {len(rows[0])}"
                )
            rows.append(a)
        if not rows:
            raise InputError("pings", "is empty")
        return cls(np.stack(rows), range_m, **kwargs)

    # -- data ---------------------------------------------------------------------------

    @property
    def n_pings(self) -> int:
        """Number of pings (columns of the image)."""
        return int(self.echoes.shape[0])

    @property
    def n_samples(self) -> int:
        """Samples per ping (rows of the image)."""
        return int(self.echoes.shape[1])

    @property
    def resolution_m(self) -> float:
        """Range covered by one sample, m."""
        return self.range_m / self.n_samples

    def __repr__(self) -> str:
        return (
            f"Echogram({self.n_pings} pings x {self.n_samples} samples, "
            f"range_m={self.range_m:g}, bottom={'yes' if self.bottom_m is not None else 'no'}"
            + ("" if self.range_scale == 1.0 else f", sound_speed_m_s={self.sound_speed_m_s:g}")
            + ")"
        )

    def compute_bottom(self, mode: str = "robust", **params: Any) -> np.ndarray:
        """Find the bottom of every ping with the echo core; store it as :attr:`bottom_m`.

        The confidence of each range goes to :attr:`bottom_confidence`; in robust
        mode each ping is judged at its :attr:`start_gain_db` when known.

        Parameters
        ----------
        mode : {"robust", "seed"}
            Mode of :class:`nimscore.EchoProcessor`.
        **params
            Its constants (see :data:`nimscore.ROBUST_PARAMS`;
            :data:`nimscore.SCANNING_HEAD_PARAMS` for a head scanning sideways).

        Returns
        -------
        numpy.ndarray of float64, shape (n_pings,)
            Range per ping in metres (the echo core's range on the head's axis
            times :attr:`range_scale`), NaN where no bottom was found (read-only).
        """
        proc = EchoProcessor(self.range_setting_m, self.n_samples, mode=mode, **params)
        echoes = self.echoes if self.echoes.dtype == np.uint8 else self.echoes.astype(np.float64)
        gains = self.start_gain_db if mode == "robust" else None
        batch = proc.process_batch(echoes, gain_db=gains)
        bottom = np.array(batch.range_m, dtype=np.float64) * self.range_scale
        bottom.setflags(write=False)
        confidence = np.clip(np.array(batch.confidence, dtype=np.float64), 0.0, 1.0)
        confidence.setflags(write=False)
        self.bottom_m = bottom
        self.bottom_confidence = confidence
        log.info(
            "bottom (%s mode): %d of %d pings", mode, int(np.sum(~np.isnan(bottom))), len(bottom)
        )
        return bottom

    def to_image(self, db: bool = False) -> np.ndarray:
        """The echogram as an image: one column per ping, range increasing down the rows.

        Parameters
        ----------
        db : bool
            If true, ``20 log10`` of the intensities, relative to 1 count; values
            below the smallest positive intensity are raised to it first (so a
            ``uint8`` echo's zeros become 0 dB).

        Returns
        -------
        numpy.ndarray of float64, shape (n_samples, n_pings)
            ``image[i, j]`` is sample ``i`` of ping ``j``.
        """
        img = self.echoes.T.astype(np.float64)
        if db:
            pos = img[img > 0]
            floor = float(pos.min()) if pos.size else 1.0
            img = 20.0 * np.log10(np.maximum(img, floor))
        return img

    def polar_image(self, reduce: str = "mean", db: bool = False) -> tuple[np.ndarray, float]:
        """The pings binned by head angle: the data of the PPI view.

        Parameters
        ----------
        reduce : {"mean", "max", "last"}
            How pings of the same angle bin (several sweeps) combine.
        db : bool
            Bin the dB image (see :meth:`to_image`).

        Returns
        -------
        image : numpy.ndarray of float64, shape (n_samples, n_bins)
            Column ``k`` is the angle ``k * step`` degrees; NaN where no ping fell.
        step : float
            Angle step in degrees (the most common step between pings).

        Raises
        ------
        InputError
            If there are no head angles, or they never change.
        """
        if reduce not in ("mean", "max", "last"):
            raise InputError("reduce", f"must be 'mean', 'max' or 'last', got {reduce!r}")
        if self.head_angle_deg is None:
            raise InputError("head_angle_deg", "is needed for the polar view (a scanning head)")
        ang = np.mod(self.head_angle_deg, 360.0)
        d = np.abs(np.diff(ang))
        d = np.minimum(d, 360.0 - d)
        d = d[d > 1e-9]
        if d.size == 0:
            raise InputError("head_angle_deg", "never changes: not a scanning head")
        vals, counts = np.unique(np.round(d, 6), return_counts=True)
        step = float(vals[np.argmax(counts)])
        n_bins = max(1, round(360.0 / step))
        step = 360.0 / n_bins
        k = np.mod(np.round(ang / step).astype(np.int64), n_bins)
        img = self.to_image(db=db)
        out = np.full((self.n_samples, n_bins), np.nan)
        if reduce == "last":
            last = np.full(n_bins, -1, dtype=np.int64)
            np.maximum.at(last, k, np.arange(len(k), dtype=np.int64))
            hit = last >= 0
            out[:, hit] = img[:, last[hit]]
        elif reduce == "max":
            acc = np.full((self.n_samples, n_bins), -np.inf)
            np.maximum.at(acc.T, k, img.T)
            out = np.where(np.isinf(acc), np.nan, acc)
        else:
            s = np.zeros((self.n_samples, n_bins))
            np.add.at(s.T, k, img.T)
            c = np.bincount(k, minlength=n_bins).astype(np.float64)
            with np.errstate(invalid="ignore", divide="ignore"):
                out = np.where(c > 0, s / c, np.nan)
        return out, step
