"""The recording container: every record of a ``.852`` file with one sample count.

:class:`Recording852` holds the records and their column arrays (echoes, range,
profile range, head angle, gain, timestamps). :func:`~nimscore.io.read_852` builds
one from arrays straight away and its records on first use; ``Recording852(records)``
builds one from records (for example those of :func:`~nimscore.io.iter_852`).
"""

from __future__ import annotations

import datetime as dt
import os
import threading
from collections.abc import Iterable
from dataclasses import FrozenInstanceError
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import FormatError, InputTypeError
from .layout852 import REPLY_OFFSET, LazyRecords, Record852

if TYPE_CHECKING:
    import xarray

__all__ = ["Recording852"]


def _readonly(values: Iterable[object], dtype: str | type) -> np.ndarray:
    array = np.array(list(values), dtype=dtype)
    array.setflags(write=False)
    return array


def _check_records(records: tuple[Record852, ...]) -> None:
    """A recording needs at least one record, all with the same sample count."""
    for i, record in enumerate(records):
        if not isinstance(record, Record852):
            raise InputTypeError(
                "records", f"item {i} is a {type(record).__name__}, not a Record852"
            )
    if not records:
        raise FormatError("no records")
    counts: dict[tuple[str, int], int] = {}
    for record in records:
        key = (record.header.kind, record.header.data_bytes)
        counts[key] = counts.get(key, 0) + 1
    if len({samples for _, samples in counts}) > 1:
        found = ", ".join(
            f"{n} {kind} records with {samples} samples" for (kind, samples), n in counts.items()
        )
        raise FormatError(
            f"records have different sample counts ({found}); a Recording852 needs one "
            "count, use iter_852 to read such files record by record"
        )


_COLUMNS = ("echoes", "range_m", "profile_range_m", "head_angle_deg", "start_gain_db", "timestamps")


class Recording852:
    """All records of a ``.852`` file with one sample count, plus column arrays.

    Build it with :func:`read_852`, or from records: ``Recording852(records)``. Every
    array is read-only and has one entry (row) per record. Instances are immutable
    (assigning an attribute raises :class:`dataclasses.FrozenInstanceError`) and compare
    by identity.

    Parameters
    ----------
    records : iterable of Record852
        At least one record; all must have the same number of echo samples.

    Attributes
    ----------
    records : tuple of Record852
        The records in file order. A recording from the fast path of :func:`read_852`
        builds this tuple the first time it is used (then keeps it), so reading only
        the arrays never pays for one Python object per ping.
    echoes : numpy.ndarray
        ``uint8`` array of shape ``(n_pings, n_samples)``, C-contiguous.
    range_m : numpy.ndarray
        ``float64`` range setting per ping, in metres.
    profile_range_m : numpy.ndarray
        ``float64`` profile range in metres (``profile_range_cm / 100``), NaN where the
        device reported 0.
    head_angle_deg : numpy.ndarray
        ``float64`` head angle per ping.
    head_id : numpy.ndarray
        ``uint8`` head ID per ping (0x10 the scanning head, 0x11.. an echo sounder), a
        property decoded on use.
    start_gain_db : numpy.ndarray
        ``float64`` start gain per ping.
    timestamps : numpy.ndarray
        ``datetime64[ms]`` naive timestamps per ping, as recorded: never sorted (real
        loggers step backwards, e.g. ``.95 -> .81 -> .20`` within a second), ``NaT``
        where the record's date/time strings do not parse.
    n_bad_times : int
        How many records have such an unparseable date/time (``NaT`` in
        :attr:`timestamps`, ``None`` in ``Record852.timestamp``); their echoes and
        replies are kept.

    Raises
    ------
    FormatError
        If there are no records, or their sample counts differ (the message names the
        counts found and points to :func:`iter_852`).
    InputTypeError
        If an item of `records` is not a :class:`Record852`.
    """

    __slots__ = (
        "_kinds",
        "_lazy",
        "_lock",
        "_n",
        "_records",
        "echoes",
        "head_angle_deg",
        "n_bad_times",
        "profile_range_m",
        "range_m",
        "start_gain_db",
        "timestamps",
    )

    echoes: np.ndarray
    range_m: np.ndarray
    profile_range_m: np.ndarray
    head_angle_deg: np.ndarray
    start_gain_db: np.ndarray
    timestamps: np.ndarray
    n_bad_times: int
    _records: tuple[Record852, ...] | None
    _lazy: LazyRecords | None
    _lock: threading.Lock
    _kinds: str
    _n: int

    def __init__(self, records: Iterable[Record852]) -> None:
        records = tuple(records)
        _check_records(records)
        headers = [r.header for r in records]
        echoes = np.stack([r.echo for r in records])
        echoes.setflags(write=False)
        profile = np.array([h.profile_range_cm for h in headers], dtype=np.float64) / 100
        profile[profile == 0] = np.nan
        profile.setflags(write=False)
        self._init(
            records=records,
            lazy=None,
            kinds="/".join(sorted({h.kind for h in headers})),
            n_bad_times=sum(r.timestamp is None for r in records),
            echoes=echoes,
            range_m=_readonly((h.range_m for h in headers), np.float64),
            profile_range_m=profile,
            head_angle_deg=_readonly((h.head_angle_deg for h in headers), np.float64),
            start_gain_db=_readonly((r.start_gain_db for r in records), np.float64),
            timestamps=_readonly((r.timestamp for r in records), "datetime64[ms]"),
        )

    def _init(
        self,
        *,
        records: tuple[Record852, ...] | None,
        lazy: LazyRecords | None,
        kinds: str,
        n_bad_times: int,
        **columns: np.ndarray,
    ) -> None:
        set_ = object.__setattr__
        set_(self, "n_bad_times", n_bad_times)
        set_(self, "_records", records)
        set_(self, "_lazy", lazy)
        set_(self, "_lock", threading.Lock())
        set_(self, "_kinds", kinds)
        set_(self, "_n", len(columns["echoes"]))
        for name in _COLUMNS:
            set_(self, name, columns[name])

    @classmethod
    def _from_columns(
        cls, lazy: LazyRecords, kind: str, *, n_bad_times: int, **columns: np.ndarray
    ) -> Recording852:
        """A recording whose records are built from ``lazy`` when first needed."""
        self = cls.__new__(cls)
        self._init(records=None, lazy=lazy, kinds=kind, n_bad_times=n_bad_times, **columns)
        return self

    @property
    def records(self) -> tuple[Record852, ...]:
        """The records in file order (built on first use after the fast path)."""
        records = self._records
        if records is None:
            with self._lock:
                records = self._records
                if records is None:
                    assert self._lazy is not None
                    records = self._lazy.build(self.echoes, self.timestamps)
                    object.__setattr__(self, "_records", records)
                    object.__setattr__(self, "_lazy", None)
        return records

    def to_xarray(
        self,
        *,
        source: str | os.PathLike[str] | None = None,
        sound_speed_m_s: float | None = None,
        sound_speed_source: str | None = None,
        utc_offset_h: float | None = None,
    ) -> xarray.Dataset:
        """This recording as an :class:`xarray.Dataset` (needs the ``[xarray]`` extra).

        Dimensions ``ping_time`` x ``range_sample``: the echo bytes as ``backscatter_r``
        (uint8 counts, uncalibrated: not Sv), ``echo_range`` in metres at the stated sound
        speed, the device's own bottom and every ping's settings. The arguments and the
        variables are those of :func:`nimscore.io.xarray852.to_xarray`, which does the
        work; :func:`nimscore.io.xarray852.write_dataset` writes the result as NetCDF or
        Zarr.

        Raises
        ------
        MissingDependencyError
            If xarray is not installed (``pip install "nimscore[xarray]"``).

        Examples
        --------
        >>> import datetime as dt
        >>> import numpy as np
        >>> from nimscore.devices.sonar852 import encode_reply
        >>> from nimscore.io import encode_shot
        >>> from nimscore.io.layout852 import parse_shot
        >>> frame = encode_reply(np.zeros(252, np.uint8))
        >>> shot = encode_shot(frame, timestamp=dt.datetime(2026, 1, 2))
        >>> ds = Recording852([parse_shot(shot)]).to_xarray()
        >>> dict(ds.sizes), float(ds.sound_speed)
        ({'ping_time': 1, 'range_sample': 252}, 1500.0)
        """
        from .xarray852 import to_xarray

        return to_xarray(
            self, source=source, sound_speed_m_s=sound_speed_m_s,
            sound_speed_source=sound_speed_source, utc_offset_h=utc_offset_h,
        )  # fmt: skip

    @property
    def head_id(self) -> np.ndarray:
        """``uint8`` head ID per ping (reply byte 3: 0x10 the scanning head, 0x11.. an
        echo sounder), read-only.

        Decoded from the kept headers on the fast path of :func:`read_852` (no Python
        object per ping), else from :attr:`records`.

        Examples
        --------
        >>> import numpy as np
        >>> from nimscore.devices.sonar852 import encode_reply
        >>> from nimscore.io.layout852 import parse_shot
        >>> from nimscore.io import encode_shot
        >>> echo = np.zeros(252, np.uint8)
        >>> shots = [encode_shot(encode_reply(echo, head_id=h)) for h in (0x10, 0x11)]
        >>> Recording852([parse_shot(s) for s in shots]).head_id.tolist()
        [16, 17]
        """
        lazy = self._lazy
        if lazy is not None:
            from ..devices.sonar852.codec import decode_headers

            ids = np.asarray(decode_headers(lazy.head[:, REPLY_OFFSET:])["head_id"], np.uint8)
        else:
            ids = np.array([r.header.head_id for r in self.records], dtype=np.uint8)
        ids.setflags(write=False)
        return ids

    @property
    def n_samples(self) -> int:
        """Number of echo samples per ping (252, 500, or 0 for IPX-only files)."""
        return int(self.echoes.shape[1])

    def __len__(self) -> int:
        """Number of pings (records)."""
        return self._n

    def _first_last(self) -> tuple[dt.datetime | None, dt.datetime | None]:
        records = self._records
        if records is not None:
            return records[0].timestamp, records[-1].timestamp
        # fast path: the stamps are whole milliseconds, so datetime64[ms] holds them exactly
        first, last = self.timestamps[[0, -1]].astype("datetime64[us]").tolist()
        return first, last

    def __repr__(self) -> str:
        first, last = ("NaT" if t is None else t.isoformat() for t in self._first_last())
        bad = f", n_bad_times={self.n_bad_times}" if self.n_bad_times else ""
        return (
            f"Recording852(n_pings={len(self)}, n_samples={self.n_samples}, "
            f"kind={self._kinds}, first={first}, last={last}{bad})"
        )

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        with self._lock:  # _records and _lazy change together
            names = (*_COLUMNS, "_kinds", "_n", "n_bad_times", "_records", "_lazy")
            return {name: getattr(self, name) for name in names}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_lock", threading.Lock())
        # pickle restores arrays writeable: make them read-only again
        arrays = [getattr(self, name) for name in _COLUMNS]
        if self._lazy is not None:
            arrays.append(self._lazy.head)
        if self._records is not None:
            arrays.extend(record.echo for record in self._records)
        for array in arrays:
            array.setflags(write=False)
