"""Streaming decoder of the two Hall switches on the shuttle (seed §3.4, appendix A.3).

The seed's ``hall.py`` waited for a voltage below the threshold, grabbed a
buffer, and squeezed the samples into bits. :class:`HallDecoder` does the same
on a stream that may be cut anywhere, keeping its state between calls.

Housings
--------
**The seed's housing (the default, ``sensor_gap_m=0``).** "Two Hall sensors are
directed at opposing sides of the cable" (§3.4): both switches sit at one
position along the cable, one each side, because the cable twists and a magnet
may face either sensor or lie between them and be seen by both. Their inverted
outputs are OR-ed as they come (the seed's logical OR). Two sensors at one
position cannot tell which way the cable runs, so the direction, and the speed
that sets the bit length in samples, come from the **signed speed the
controller commands**, ``speed_mps`` of :meth:`HallDecoder.feed`: **positive up
the cable** (towards larger positions, the direction the markers' start bits
lead), negative down. It is required in this housing.

**The offset housing (``sensor_gap_m > 0``)**, for teams that build one: sensor 2
sits ``sensor_gap_m`` up the cable from sensor 1, so without a commanded speed
the order in which the two see a magnet gives the direction and the lag the
speed (step 3).

Steps
-----
1. **Threshold and invert** each channel: a Hall switch pulls its output low
   near a magnet, so ``volts < threshold_v`` is a ``1``.
2. **Bursts.** A marker is a burst of activity on either channel, closed by
   ``quiet_s`` seconds without any (long enough for a marker plus the sensor
   gap at ``min_speed_mps``). Samples of an open burst are kept for the next call.
3. **Speed and direction.** With ``speed_mps`` (signed: + up the cable, as the
   motor controller commands it; the seed hard-wired ``velocity`` and
   ``direction``) the median over the burst is used (a burst over which it
   changes sign or is zero is dropped: the shuttle stopped or turned on the
   marker). Without it (offset housing only), both come from
   the **order of the two sensors**: sensor 2 sits ``sensor_gap_m`` up the cable
   from sensor 1, so moving up it sees each magnet ``sensor_gap_m / v`` earlier,
   moving down as much later. The lag is the peak of the cross-correlation of the
   two channels; the strongest peaks are tried in turn until one decodes. (The
   seed's other option, the start bit's duration, is not used: the on-length of
   a pulse depends on which side of the twisted cable the magnet faces, a factor
   of two or more.) A burst where the two channels share no magnet reuses the
   last estimate.
4. **OR of the channels.** In the seed's housing the two inverted channels are
   OR-ed sample by sample (the seed's logical OR); in the offset housing channel
   2 is first shifted by the lag onto channel 1's time line.
5. **Debouncing.** A magnet's flux is weakest at its centre (§3.3: "the
   resulting signals often contain gaps"), and a switch near its threshold
   chatters, so one magnet may give two or more pulses; holes of up to
   ``max(2, 0.3 * samples_per_bit)`` samples (the seed's ``0.3 *
   samplesperbit``) inside a pulse are filled; what is then shorter than 0.15
   of a slot (a noise spike: runs of up to 1 sample at 0.3 m/s, 8 at 0.05 m/s)
   is dropped.
6. **Run lengths to bits.** ``samples_per_bit = bit_length_m * rate / speed``
   (the seed's equation). A magnet's pulse is shorter than its slot, so the
   slot of each pulse is the run length from the first pulse's centre to its
   centre over ``samples_per_bit``, rounded (the seed's rounding of pulse and
   gap lengths separately loses slots when a pulse is under half a slot); the
   slot pitch is then refined by least squares, and a pulse more than
   ``bit_tolerance`` slot off the grid rejects the burst.
7. **Start bit and code.** Moving up, the start bit is the first pulse; moving
   down, the last, and the bits are reversed. Trailing zeros are implied up to
   the ``n + 1`` bits of a marker.
8. **Lookup with neighbour verification.** The code gives the marker's
   position; the detection is ``verified`` when that marker is the neighbour of
   the previous one in the direction of travel (the same marker after a
   reversal), as the seed's ``codes[code][0] == current_pos`` test. A code not
   in the table but one bit from the expected neighbour's is corrected to it.
   For a De Bruijn cable each burst is one slot's bit, fed to a
   :class:`~nimscore.localization.codes.SequenceTracker`.

A detection's ``time`` is when sensor 1 (in the seed's housing: the housing)
was over the start bit (or the slot's clock magnet): the instant to correlate
with the motor ticks.

Examples
--------
The seed's housing, moving up the cable at a commanded +0.1 m/s:

>>> import numpy as np
>>> from nimscore.localization import CableLayout
>>> lay = CableLayout(20.0, 5.0)
>>> dec = HallDecoder(lay)
>>> t = np.arange(0, 70, 0.005)
>>> x = 4.0 + 0.1 * t                        # sensor position, 0.1 m/s up the cable
>>> near = np.min(np.abs(x[:, None] - lay.magnet_positions()), axis=1) < 0.003
>>> volts = np.where(near, 0.2, 4.8)
>>> [(d.position_m, d.code, d.direction) for d in dec.feed(t, volts, volts, 0.1)]
[(5.0, '001', 1), (10.0, '011', 1)]
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, InputTypeError
from .codes import SequenceTracker, hamming
from .layout import CableLayout

__all__ = ["Detection", "HallDecoder"]

log = logging.getLogger(__name__)

#: Shortest pulse kept, in bit slots (after hole filling): 2.25 mm of 15 mm slots.
_MIN_PULSE_SLOTS = 0.15

#: Longest burst timeout, in samples (10 min at 200 Hz); the buffer holds up to 20.
_MAX_QUIET_SAMPLES = 120_000


@dataclass(frozen=True)
class Detection:
    """One decoded marker (or De Bruijn slot).

    Attributes
    ----------
    time : float
        When sensor 1 was over the marker's start bit (the slot's clock magnet), s.
    position_m : float
        The marker's position along the cable, metres.
    direction : int
        +1 moving up the cable (increasing position), -1 down.
    code : str
        The Gray word (without start bit), or the De Bruijn window ending at the slot.
    verified : bool
        Consistent with the previous detection (its neighbour in the direction of
        travel, or the same marker after a reversal; for De Bruijn, read as expected
        while tracking).
    corrected : bool
        The code read was one bit off and was corrected to the expected one.
    speed_mps : float
        The speed used to decode, m/s (unsigned).
    """

    time: float
    position_m: float
    direction: int
    code: str
    verified: bool = False
    corrected: bool = False
    speed_mps: float = float("nan")


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of True in a boolean array."""
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(m)
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _fill_gaps(mask: np.ndarray, max_gap: int) -> np.ndarray:
    """Fill runs of False of at most ``max_gap`` samples between two runs of True."""
    starts, ends = _runs(mask)
    out = mask.copy()
    if starts.size > 1:
        gap = starts[1:] - ends[:-1]
        for s, e in zip(ends[:-1][gap <= max_gap], starts[1:][gap <= max_gap], strict=True):
            out[s:e] = True
    return out


def _pulses(mask: np.ndarray, spb: float) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends of the magnets' pulses in ``mask``, ``spb`` samples per bit slot.

    Holes of up to ``max(2, 0.3 * spb)`` samples are filled (the magnet's
    low-flux centre, a switch chattering at its threshold), then runs shorter
    than ``_MIN_PULSE_SLOTS * spb`` are dropped: a magnet holds a switch on for
    a good part of a slot, a noise spike for a sample.
    """
    starts, ends = _runs(_fill_gaps(mask, max(2, int(0.3 * spb))))
    keep = ends - starts >= _MIN_PULSE_SLOTS * spb
    return starts[keep], ends[keep]


class HallDecoder:
    """Decode Hall switch samples, fed in chunks of any size, into marker detections.

    Speeds are signed: **+ is up the cable** (increasing position), - down, as
    the motor controller commands them; a detection's ``direction`` is +1 / -1
    likewise. See the module docstring for the two housings.

    Parameters
    ----------
    layout : CableLayout
        The cable being read.
    sample_rate_hz : float
        ADC sample rate (the seed's 200 Hz).
    threshold_v : float
        Below this a channel reads a magnet. The seed's code used 1.0 V, its text
        4 V; the default is mid-rail for switches pulling 5 V to about 0.2 V.
    sensor_gap_m : float
        How far up the cable sensor 2 sits from sensor 1. The default 0 is the
        seed's housing, the two switches facing each other across the cable at
        one position; it needs the commanded ``speed_mps`` in :meth:`feed`. A
        positive gap (e.g. 0.04 for sensors 4 cm apart) is the offset housing,
        which can also estimate speed and direction from the two sensors.
    min_speed_mps, max_speed_mps : float
        Speeds the shuttle may pass a marker at; they set the burst timeout
        (a marker's length over ``min_speed_mps``, at most 120 000 samples) and
        the lags searched when the speed is not given.
    bit_tolerance : float
        Largest distance, in slots, of a pulse from the slot grid.

    Attributes
    ----------
    detections : list of Detection
        Everything decoded so far.
    rejected : int
        Bursts that could not be decoded.
    """

    def __init__(
        self,
        layout: CableLayout,
        sample_rate_hz: float = 200.0,
        threshold_v: float = 2.5,
        *,
        sensor_gap_m: float = 0.0,
        min_speed_mps: float = 0.03,
        max_speed_mps: float = 0.5,
        bit_tolerance: float = 0.35,
    ) -> None:
        if not isinstance(layout, CableLayout):
            raise InputTypeError("layout", f"must be a CableLayout, got {type(layout).__name__}")
        self.layout = layout
        self.fs = validate.positive("sample_rate_hz", sample_rate_hz)
        self.threshold_v = validate.finite("threshold_v", threshold_v)
        self.sensor_gap_m = validate.finite("sensor_gap_m", sensor_gap_m)
        if self.sensor_gap_m < 0:
            raise InputError("sensor_gap_m", f"must be >= 0, got {sensor_gap_m}")
        self.min_speed_mps = validate.positive("min_speed_mps", min_speed_mps)
        self.max_speed_mps = validate.positive("max_speed_mps", max_speed_mps)
        if self.max_speed_mps <= self.min_speed_mps:
            raise InputError("max_speed_mps", "must exceed min_speed_mps")
        self.bit_tolerance = validate.positive("bit_tolerance", bit_tolerance)
        span = layout.marker_length_m + self.sensor_gap_m + layout.bit_length_m
        self.quiet_s = span / self.min_speed_mps
        if not self.quiet_s * self.fs <= _MAX_QUIET_SAMPLES:
            # the buffer holds up to 20 burst timeouts: bound it before allocating
            raise InputError(
                "min_speed_mps",
                f"{min_speed_mps} m/s at {sample_rate_hz} Hz: a marker {span:.3g} m long "
                f"would need a burst timeout over {_MAX_QUIET_SAMPLES} samples",
            )
        self._quiet_n = max(3, math.ceil(self.quiet_s * self.fs))
        self._max_n = 20 * self._quiet_n
        if self.quiet_s >= layout.spacing_m / self.max_speed_mps:
            log.warning(
                "markers %.3g m apart pass in %.3g s at %.3g m/s, under the %.3g s burst timeout",
                layout.spacing_m,
                layout.spacing_m / self.max_speed_mps,
                self.max_speed_mps,
                self.quiet_s,
            )
        self.reset()

    def reset(self) -> None:
        """Forget everything (as after a power loss)."""
        self._t = np.empty(0)
        self._t_last = -math.inf  # the last sample time fed
        self._a1 = np.empty(0, bool)
        self._a2 = np.empty(0, bool)
        self._v = np.empty(0)
        self._last: Detection | None = None
        self._hint: tuple[int, float] | None = None
        self._tracker = (
            SequenceTracker(self.layout.sequence, self.layout.n_bits)
            if self.layout.sequence is not None
            else None
        )
        self.detections: list[Detection] = []
        self.rejected = 0

    # ------------------------------------------------------------------ streaming

    def feed(
        self,
        times: Any,
        ch1_volts: Any,
        ch2_volts: Any,
        speed_mps: Any = None,
    ) -> list[Detection]:
        """Add samples; return the markers completed by them.

        Parameters
        ----------
        times : array_like
            Sample times, seconds, increasing (sample spacing ``1 / sample_rate_hz``).
        ch1_volts, ch2_volts : array_like
            The two sensors' outputs, volts, as long as ``times``.
        speed_mps : float or array_like, optional
            The speed the controller commands, m/s, signed: **+ up the cable**
            (increasing position), - down; one value or one per sample (NaN:
            unknown). Required with ``sensor_gap_m=0`` (the seed's housing);
            with an offset housing, speed and direction are estimated from the
            two sensors where it is missing (see the module docstring).

        Returns
        -------
        list of Detection
        """
        t = validate.array("times", times, np.float64)
        c1 = validate.array("ch1_volts", ch1_volts, np.float64)
        c2 = validate.array("ch2_volts", ch2_volts, np.float64)
        if not (t.size == c1.size == c2.size):
            raise InputError("ch2_volts", f"lengths differ: {t.size}, {c1.size}, {c2.size}")
        if speed_mps is None:
            if self.sensor_gap_m == 0:
                raise InputError(
                    "speed_mps",
                    "is required with sensor_gap_m=0: two sensors at one position "
                    "cannot tell the direction (pass the commanded signed speed, + up the cable)",
                )
            v = np.full(t.size, np.nan)
        else:
            sp = validate.array("speed_mps", speed_mps, np.float64, ndim=None)
            if sp.ndim > 1:
                raise InputTypeError("speed_mps", f"must be a number or 1-D, got {sp.ndim}-D")
            sp = sp.ravel()
            if sp.size not in (1, t.size):
                raise InputError(
                    "speed_mps", f"must be one value or one per sample ({t.size}), got {sp.size}"
                )
            v = np.broadcast_to(sp, t.shape)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(c1)) and np.all(np.isfinite(c2))):
            raise InputError("times", "times and volts must be finite")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise InputError("times", "must be increasing")
        if t.size and t[0] <= self._t_last:
            # the last time fed, not the buffer's: the buffer is empty between bursts
            raise InputError("times", "must continue after the previous call's")
        if t.size:
            self._t_last = float(t[-1])
        self._t = np.concatenate((self._t, t))
        self._a1 = np.concatenate((self._a1, c1 < self.threshold_v))
        self._a2 = np.concatenate((self._a2, c2 < self.threshold_v))
        self._v = np.concatenate((self._v, v))
        return self._process(final=False)

    def flush(self) -> list[Detection]:
        """Decode a burst still open at the end of the data."""
        return self._process(final=True)

    def _keep(self, start: int) -> None:
        self._t, self._a1 = self._t[start:], self._a1[start:]
        self._a2, self._v = self._a2[start:], self._v[start:]

    def _process(self, final: bool) -> list[Detection]:
        out: list[Detection] = []
        while self._t.size:
            act = np.flatnonzero(self._a1 | self._a2)
            if act.size == 0:
                self._keep(self._t.size)
                break
            if act[0] > 0:
                self._keep(int(act[0]))
                act = act - act[0]
            gaps = np.flatnonzero(np.diff(act) > self._quiet_n)
            if gaps.size:
                end = int(act[gaps[0]]) + 1
            elif self._t.size - 1 - act[-1] >= self._quiet_n or final:
                end = int(act[-1]) + 1
            elif self._t.size > self._max_n:
                log.warning("burst longer than %d samples dropped (shuttle parked?)", self._max_n)
                self.rejected += 1
                self._keep(self._t.size - self._quiet_n)
                continue
            else:
                break
            det = self._decode(self._t[:end], self._a1[:end], self._a2[:end], self._v[:end])
            self._keep(end)
            if det is None:
                self.rejected += 1
            else:
                out.append(det)
                self.detections.append(det)
                self._last = det
        return out

    # ------------------------------------------------------------------ one burst

    def _candidates(self, a1: np.ndarray, a2: np.ndarray, v: np.ndarray) -> list[tuple[int, float]]:
        good = v[np.isfinite(v)]
        if good.size:
            if good.min() <= 0 <= good.max():
                return []  # stopped or reversed over the marker: its bits are scrambled
            vm = float(np.median(good))
            return [(1 if vm > 0 else -1, abs(vm))]
        out: list[tuple[int, float]] = []
        if self.sensor_gap_m > 0 and a1.any() and a2.any():
            x1, x2 = a1.astype(np.float64), a2.astype(np.float64)
            corr = np.correlate(x1, x2, "full")
            lags = np.arange(-(x2.size - 1), x1.size)
            lo = self.sensor_gap_m * self.fs / self.max_speed_mps
            hi = self.sensor_gap_m * self.fs / self.min_speed_mps
            ok = (np.abs(lags) >= lo) & (np.abs(lags) <= hi)
            c = np.where(ok, corr, 0.0)
            peaks = np.flatnonzero((c[1:-1] > 0) & (c[1:-1] >= c[:-2]) & (c[1:-1] > c[2:])) + 1
            for i in peaks[np.argsort(-c[peaks], kind="stable")][:6]:
                den = c[i - 1] - 2 * c[i] + c[i + 1]
                lag = lags[i] + (0.5 * (c[i - 1] - c[i + 1]) / den if den < 0 else 0.0)
                if lag != 0:
                    out.append((1 if lag > 0 else -1, self.sensor_gap_m * self.fs / abs(lag)))
        if not out and self._hint is not None:
            out.append(self._hint)
        return out

    def _decode(
        self, t: np.ndarray, a1: np.ndarray, a2: np.ndarray, v: np.ndarray
    ) -> Detection | None:
        a1f, a2f = _fill_gaps(a1, 2), _fill_gaps(a2, 2)
        best: tuple[float, int, tuple[str, float, float]] | None = None
        for direction, speed in self._candidates(a1f, a2f, v):
            read = self._read(t, a1, a2, direction, speed)
            if read is None or not self._plausible(read[0], direction):
                continue
            if best is None or read[3] < best[0]:
                best = (read[3], direction, read[:3])
        if best is None:
            log.debug("burst at t=%.3f s not decoded", t[0])
            return None
        _, direction, (marker, when, speed_fit) = best
        det = self._lookup(marker, when, direction, speed_fit)
        if det is not None and not np.isfinite(v).any():
            self._hint = (direction, speed_fit)
        return det

    def _plausible(self, marker: str, direction: int) -> bool:
        """Could these marker bits be on this cable (no state changed)?"""
        lay = self.layout
        if lay.table is None:
            return marker in ("1", "11")
        if len(marker) > lay.n_bits + 1:
            return False
        code = marker[1:].ljust(lay.n_bits, "0")
        if code in lay.table:
            return True
        expected = self._expected(direction)
        exp_code = lay.table.code_at(expected) if expected is not None else None
        return exp_code is not None and hamming(code, exp_code) == 1

    def _read(
        self, t: np.ndarray, a1: np.ndarray, a2: np.ndarray, direction: int, speed: float
    ) -> tuple[str, float, float, float] | None:
        """Marker bits (cable order, start bit first), start-bit time, fitted speed, misfit.

        The misfit is the RMS distance of the pulses from the slot grid of the
        candidate speed (before the least-squares refinement): a wrong sensor lag
        implies a wrong slot pitch.
        """
        if not (self.min_speed_mps * 0.5 <= speed <= self.max_speed_mps * 2):
            return None
        n = t.size
        spb = self.layout.bit_length_m * self.fs / speed
        shift = direction * round(self.sensor_gap_m * self.fs / speed)
        lo, hi = min(0, shift), max(n, n + shift)
        comb = np.zeros(hi - lo, bool)
        comb[-lo : n - lo] |= a1
        comb[shift - lo : shift - lo + n] |= a2
        starts, ends = _pulses(comb, spb)
        if starts.size == 0:
            return None
        centres = (starts + ends - 1) / 2.0 + lo  # ch1 sample index
        u = (centres - centres[0]) / spb
        k = np.round(u)
        # misfit from each channel's own pulses: an OR hides a misaligned channel
        each = []
        for a, off in ((a1, 0.0), (a2, direction * self.sensor_gap_m * self.fs / speed)):
            s1, e1 = _pulses(a, spb)
            each.append((s1 + e1 - 1) / 2.0 + off)
        w = (np.concatenate(each) - centres[0]) / spb
        if w.size == 0:  # only the OR of the two makes pulses long enough: judge those
            w = u
        misfit = float(np.sqrt(np.mean((w - np.round(w)) ** 2)))
        if k[-1] >= 1:
            spb_fit = float(np.sum((centres - centres[0]) * k) / np.sum(k * k))
            if abs(spb_fit / spb - 1) > 0.25:
                return None
            spb = spb_fit
            u = (centres - centres[0]) / spb
            k = np.round(u)
        if np.max(np.abs(u - k)) > self.bit_tolerance or np.any(np.diff(k) < 1):
            return None
        bits = np.zeros(int(k[-1]) + 1, dtype=np.int8)
        bits[k.astype(int)] = 1
        if direction < 0:
            bits = bits[::-1]
        start = centres[0] if direction > 0 else centres[-1]
        if n > 1:
            dt = (t[-1] - t[0]) / (n - 1)
            when = float(np.interp(start, np.arange(n), t)) if 0 <= start <= n - 1 else None
            if when is None:
                when = (
                    float(t[0] + start * dt) if start < 0 else float(t[-1] + (start - n + 1) * dt)
                )
        else:
            when = float(t[0] + start / self.fs)
        speed_fit = self.layout.bit_length_m * self.fs / spb
        return "".join(map(str, bits)), when, speed_fit, misfit

    def _expected(self, direction: int) -> float | None:
        last = self._last
        if last is None or self.layout.table is None:
            return None
        if direction != last.direction:
            return last.position_m
        return self.layout.table.neighbour(last.position_m, direction)

    def _lookup(self, marker: str, when: float, direction: int, speed: float) -> Detection | None:
        lay = self.layout
        if lay.table is None:
            assert self._tracker is not None
            if marker not in ("1", "11"):
                return None
            tracking = self._tracker.slot is not None
            slot = self._tracker.push("1" if marker == "11" else "0", direction)
            if slot is None:
                return None
            window = self._tracker.window() or ""
            corrected = self._tracker.last_corrected
            return Detection(
                when,
                slot * lay.spacing_m,
                direction,
                window,
                tracking and not corrected,
                corrected,
                speed,
            )
        n = lay.n_bits
        if len(marker) > n + 1:
            return None
        code = marker[1:].ljust(n, "0")
        entry = lay.table.get(code)
        expected = self._expected(direction)
        corrected = False
        if entry is None:
            exp_code = lay.table.code_at(expected) if expected is not None else None
            if exp_code is None or hamming(code, exp_code) != 1:
                log.info("code %s at t=%.3f s is not on this cable", code, when)
                return None
            log.info("code %s at t=%.3f s corrected to %s", code, when, exp_code)
            code, entry, corrected = exp_code, lay.table[exp_code], True
        verified = expected is not None and entry.position == expected
        if expected is not None and not verified:
            log.info(
                "marker %s at %.3f m after %.3f m: not the neighbour expected",
                code,
                entry.position,
                self._last.position_m if self._last else float("nan"),
            )
        return Detection(when, entry.position, direction, code, verified, corrected, speed)
