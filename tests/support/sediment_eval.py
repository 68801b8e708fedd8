"""Issue 14's acceptance harness: the physical bed reading scored on three generators.

Test support, simulated data only. Nothing under ``python/nimscore`` may import this module
(it imports the package, the package's simulator, ``tests.generators`` and
``tests.support.geoacoustic``). Every number it prints or returns is measured on simulated
pings and says nothing about a real bed.

What it does
------------
*Adapters* turn each generator into a list of :class:`Position` s, the way the survey would
record them: the head ``head_depth_m`` (0.05..0.5 m) below a calm surface, trained down over
a flat bed in water 1..10 m deep, 10 pings of 500 samples, at the smallest 852 range
(:data:`RANGES_M`) that holds the bed-surface-bed multiple at ``2 D + h`` with its tail
(:func:`range_setting`). Each position has its own random instrument (hidden beam, gain,
sensitivity where the generator has one); the ``settings`` passed to ``bed_reflectivity``
are only what the user knows: ``pulse_us``, ``frequency_khz`` and the TVG's
``absorption_db_m``. The truth is the generator's own normal-incidence ``20 log10 |R|``
and its physical class (:func:`physical_classes`), never the generator's sediment name: a
stiff clay that reflects like sand is "sand".

* ``"geoacoustic-APL"`` / ``"geoacoustic-JR"``: :mod:`tests.support.geoacoustic` (the
  independent generator built from the published table), ``random_scene(rng, relation)``
  with its random instrument (gain 0..16 dB, beams 8..35 deg, pulses 50..200 us, 330 or
  675 kHz). Truth: ``truth(scene)["r_db"]``.
* ``"EchoSynth"``: :class:`nimscore.sim.EchoSynth` over an infinite
  :class:`~nimscore.sim.FlatBed` of one of its five named sediments
  (:data:`nimscore.sim.SEDIMENTS`: sand, clay, mud, rock, concrete); it renders the
  bed-surface-bed multiples (``_multiples``: at ``k (D + h) - h`` from the head's depth
  and the surface behind it). Drawn here: beam width 8..30 deg, 675 or 850 kHz, pulse
  50..200 us, gain 0..16 dB, sway 0..2 deg; bubbles and noise are the simulator's own.
  Truth: the sediment's ``R``. Two properties of this simulator, not of the beds: (1) it
  gives the scattered share ``tail_fraction`` of each bounce point-like spreading, so
  the multiple's energy is ``(1 - tau) + tau (D / (2 D + h))^2`` of ``R^4 Rs^2``, about
  -3.2 dB for sand, -2.0 rock, -1.1 mud, -0.3 clay (the bracket ``[10 log M, 10 log M
  + 3 dB]`` allows 3 dB of rough-bed loss, so sand's true R lies 0.2 dB above it before
  the ping spread widens it); (2) a perfect reflector reads
  ``A0`` = 200 counts at 0 dB gain, so rock (R 0.66) and concrete (0.68) clip at every
  852 gain (all 39 rock and concrete positions of 100 at 0 dB, seed 3, saturated): its hard
  beds only ever give bounds.
* ``"AltEchoSynth"``: :class:`tests.generators.alt_echo.AltEchoSynth` (facet, Lambert and
  volume scattering, piston beam with a pedestal) over its four beds (sand, clay, mud,
  rock); it renders the multiples at ``D + (k - 1) H``. Drawn here: two-way beam width
  8..35 deg, pedestal -15..-4 dB, 330 or 675 kHz, pulse 50..200 us, water 5..25 C,
  gain 0..16 dB; ranges are limited to its 5..30 m. Truth: ``|bed.reflection|``.

*Scoring* (:func:`score`) follows the issue: the bracket ``[r_db_lo, r_db_hi]`` must contain
the true ``20 log R`` (counted over positions not flagged ``"saturated"``; a NaN bracket
counts as a miss); a label is right when it is not ``"unknown"`` and shares a class with the
true physical class set (an overlap label such as ``"sand|soft"`` is right for sand and for
soft; a true R in an overlap makes either class right).

*Calibration* (:func:`learning_curve`): the protocol of ``tests/test_label.py`` (which
imports it from here): 12 sites, each one random geoacoustic instrument at 4 dB start gain,
``n`` cores per class (table beds per class, 1.5..4 m deep, 30 pings, 10 m range), and a
hidden +5 dB instrument offset injected by adding 5 dB to each estimate's ``r_db`` and
bracket. (A sensitivity or gain change would not do: both cancel in the multiple's ratio;
a mis-known TVG law or absorption is what shifts the reading by a constant.)

Run ``python -m tests.support.sediment_eval`` (from the repository root, with the package
importable) for the tables and the learning curve; it is seeded and deterministic.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from nimscore.semantic.bed import BedEstimate, bed_reflectivity
from nimscore.semantic.calibration import SedimentCalibration
from nimscore.semantic.label import label_sediment
from nimscore.semantic.protocol import retake_gain, sediment_range_m
from tests.support import geoacoustic

__all__ = [
    "CAL_SETTINGS",
    "GENERATORS",
    "LABELS",
    "N_PINGS",
    "N_SAMPLES",
    "RANGES_M",
    "Position",
    "altecho_positions",
    "calibration_site",
    "echosynth_positions",
    "estimate",
    "estimate_once",
    "geoacoustic_positions",
    "learning_curve",
    "physical_classes",
    "range_setting",
    "score",
    "spread_points",
]

#: The 852's range settings (m).
RANGES_M: tuple[int, ...] = (5, 10, 20, 30, 40, 50)
#: Pings per position and samples per ping.
N_PINGS = 10
N_SAMPLES = 500
#: Water depth (m) and head depth below the surface (m) drawn per position.
DEPTH_M = (1.0, 10.0)
HEAD_M = (0.05, 0.5)
#: Start gain (dB, integer) and transmit pulse (us) drawn per position.
GAIN_DB = (0, 16)
PULSES_US = (50.0, 100.0, 150.0, 200.0)
#: The TVG's absorption setting (dB/m): the 852's default, known to the user.
TVG_ABSORPTION_DB_M = 0.2
#: The labels label_sediment gives without a calibration, and the true classes.
LABELS = ("hard", "hard|sand", "sand", "sand|soft", "soft", "unknown")
TRUE_CLASSES = ("hard", "hard|sand", "sand", "sand|soft", "soft")


@dataclass(frozen=True)
class Position:
    """One simulated survey position and its truth.

    Attributes
    ----------
    down : numpy.ndarray of uint8, shape (N_PINGS, N_SAMPLES)
        Pings trained down at the bed.
    range_m : float
        The 852 range setting (:func:`range_setting`).
    head_depth_m, depth_m : float
        Head depth below the surface and water depth (m), known to the survey.
    sound_speed_m_s : float
        What ``bed_reflectivity`` is told: 1500 (scale 1), because every generator here
        spaces its samples in true metres (the head knows the sound speed).
    settings : dict
        The user-known instrument settings: ``pulse_us``, ``frequency_khz``,
        ``absorption_db_m`` (the TVG's).
    gain_db : float
        Start gain (known to the user; not needed by the multiple's ratio).
    r_db : float
        True ``20 log10 |R|`` of the generator's bed (normal incidence).
    true_classes : frozenset of str
        The physical class(es) of ``r_db`` (two in an overlap of the intervals).
    bed : str
        The generator's own bed name (not the truth).
    generator : str
    reping : callable, optional
        ``reping(gain_db)`` takes the position's pings again at another start gain (the
        survey's retake rule, :func:`nimscore.semantic.protocol.retake_gain`).
    """

    down: np.ndarray
    range_m: float
    head_depth_m: float
    depth_m: float
    sound_speed_m_s: float
    settings: dict[str, float]
    gain_db: float
    r_db: float
    true_classes: frozenset[str]
    bed: str
    generator: str
    reping: Callable[[float], np.ndarray] | None = field(default=None, compare=False)


def physical_classes(r_db: float) -> frozenset[str]:
    """The physical class set of a true ``20 log10 R`` (sediment.md section 1 intervals).

    >>> sorted(physical_classes(-12.0)), sorted(physical_classes(-3.0))
    (['sand', 'soft'], ['hard'])
    """
    return frozenset(geoacoustic.physical_class(r_db).split("|"))


def range_setting(depth_m: float, head_depth_m: float, ranges: Sequence[int] = RANGES_M) -> float:
    """The survey's range for sediment pings: :func:`nimscore.semantic.protocol.sediment_range_m`
    (the smallest range holding the echo at ``3 D + 2 h`` with its tail, else the multiple
    at ``2 D + h``).

    >>> range_setting(3.0, 0.2), range_setting(10.0, 0.3)
    (20.0, 40.0)
    """
    return float(sediment_range_m(depth_m, head_depth_m, ranges))


def _draw_geometry(rng: np.random.Generator) -> tuple[float, float]:
    head = float(rng.uniform(*HEAD_M))
    depth = float(rng.uniform(max(DEPTH_M[0], head + 0.5), DEPTH_M[1]))
    return depth, head


def geoacoustic_positions(
    n: int, seed: int = 0, relation: str = "APL", gain_db: float | None = None
) -> list[Position]:
    """``n`` positions of the independent generator (``relation`` "APL" or "JR").

    ``gain_db`` fixes the start gain (default: the random instrument's, 0..16 dB).
    """
    rng = np.random.default_rng([seed, 0 if relation == "APL" else 1])
    out = []
    for _ in range(n):
        inst = None
        if gain_db is not None:
            inst = dataclasses.replace(geoacoustic.random_instrument(rng), gain_db=float(gain_db))
        sc = geoacoustic.random_scene(rng, relation=relation, depth_m=DEPTH_M, instrument=inst)
        inst = sc.instrument
        r_m = range_setting(sc.depth_m, sc.head_depth_m)
        down = geoacoustic.pings(sc, N_PINGS, r_m, N_SAMPLES, rng)

        def reping(g: float, sc: geoacoustic.Scene = sc, r_m: float = r_m) -> np.ndarray:
            at = dataclasses.replace(sc, instrument=dataclasses.replace(sc.instrument, gain_db=g))
            return geoacoustic.pings(at, N_PINGS, r_m, N_SAMPLES, rng)

        settings = {
            "pulse_us": inst.pulse_us,
            "frequency_khz": inst.frequency_khz,
            "absorption_db_m": inst.tvg_alpha_db_m,
        }
        r_db = float(geoacoustic.truth(sc)["r_db"])  # type: ignore[arg-type]
        out.append(
            Position(down, r_m, sc.head_depth_m, sc.depth_m, 1500.0, settings, inst.gain_db,
                     r_db, physical_classes(r_db), sc.bed.name, f"geoacoustic-{relation}",
                     reping)
        )  # fmt: skip
    return out


def echosynth_positions(n: int, seed: int = 0, gain_db: float | None = None) -> list[Position]:
    """``n`` positions of :class:`nimscore.sim.EchoSynth` over flat beds (module docstring).

    ``gain_db`` fixes the start gain (default: 0..16 dB).
    """
    from nimscore.sim import SEDIMENTS, EchoSynth, FlatBed, Pose, World

    rng = np.random.default_rng([seed, 2])
    names = sorted(SEDIMENTS)
    out = []
    for _ in range(n):
        name = names[int(rng.integers(len(names)))]
        sed = SEDIMENTS[name]
        depth, head = _draw_geometry(rng)
        freq = float(rng.choice([675.0, 850.0]))
        pulse = float(rng.choice(PULSES_US))
        gain = float(rng.integers(GAIN_DB[0], GAIN_DB[1] + 1))
        gain = gain if gain_db is None else float(gain_db)
        width = float(rng.uniform(8.0, 30.0))
        sway = float(rng.uniform(0.0, 2.0))
        world = World(FlatBed(depth), sediments=sed, name=f"flat {name} {depth:.2f} m")
        synth = EchoSynth(world, seed=int(rng.integers(2**31)), beam_width_deg=width)
        r_m = range_setting(depth, head)
        pose = Pose(0.0, 0.0, head)

        def es_ping(g: float, synth=synth, pose=pose, r_m=r_m, pulse=pulse, freq=freq,
                    sway=sway) -> np.ndarray:  # fmt: skip
            return np.array(
                [
                    synth.ping(pose, train_deg=0.0, range_m=r_m, n_samples=N_SAMPLES, gain_db=g,
                               pulse_us=pulse, frequency_khz=freq, sway_deg=sway).echo
                    for _ in range(N_PINGS)
                ]
            )  # fmt: skip

        down = es_ping(gain)
        settings = {
            "pulse_us": pulse,
            "frequency_khz": freq,
            "absorption_db_m": TVG_ABSORPTION_DB_M,
        }
        r_db = 20 * math.log10(sed.R)
        out.append(
            Position(down, r_m, head, depth, 1500.0, settings, gain, r_db,
                     physical_classes(r_db), name, "EchoSynth", es_ping)
        )  # fmt: skip
    return out


def altecho_positions(n: int, seed: int = 0, gain_db: float | None = None) -> list[Position]:
    """``n`` positions of :class:`tests.generators.alt_echo.AltEchoSynth` (module docstring).

    ``gain_db`` fixes the start gain (default: 0..16 dB).
    """
    from tests.generators.alt_echo import ALT_BEDS, AltEchoSynth
    from tests.generators.alt_echo import RANGES_M as ALT_RANGES

    rng = np.random.default_rng([seed, 3])
    names = sorted(ALT_BEDS)
    out = []
    for _ in range(n):
        name = names[int(rng.integers(len(names)))]
        depth, head = _draw_geometry(rng)
        freq = float(rng.choice([330.0, 675.0]))
        pulse = float(rng.choice(PULSES_US))
        gain = float(rng.integers(GAIN_DB[0], GAIN_DB[1] + 1))
        gain = gain if gain_db is None else float(gain_db)
        synth = AltEchoSynth(
            seed=int(rng.integers(2**31)),
            frequency_khz=freq,
            beam_width_deg=float(rng.uniform(8.0, 35.0)),
            beam_pedestal_db=float(rng.uniform(-15.0, -4.0)),
            pulse_us=pulse,
            water_temperature_c=float(rng.uniform(5.0, 25.0)),
            tvg_absorption_db_m=TVG_ABSORPTION_DB_M,
        )
        r_m = range_setting(depth, head, ALT_RANGES)

        def alt_ping(g: float, synth=synth, name=name, depth=depth, r_m=r_m,
                     head=head) -> np.ndarray:  # fmt: skip
            return synth.pings(name, depth, N_PINGS, r_m, N_SAMPLES, g, head)

        down = alt_ping(gain)
        settings = {
            "pulse_us": pulse,
            "frequency_khz": freq,
            "absorption_db_m": TVG_ABSORPTION_DB_M,
        }
        r_db = 20 * math.log10(abs(ALT_BEDS[name].reflection))
        out.append(
            Position(down, r_m, head, depth, 1500.0, settings, gain, r_db,
                     physical_classes(r_db), name, "AltEchoSynth", alt_ping)
        )  # fmt: skip
    return out


#: Generator name -> ``positions(n, seed, gain_db=None)``.
GENERATORS: dict[str, Callable[..., list[Position]]] = {
    "geoacoustic-APL": lambda n, seed=0, gain_db=None: geoacoustic_positions(
        n, seed, "APL", gain_db
    ),
    "geoacoustic-JR": lambda n, seed=0, gain_db=None: geoacoustic_positions(n, seed, "JR", gain_db),
    "EchoSynth": echosynth_positions,
    "AltEchoSynth": altecho_positions,
}


def _read(pos: Position, down: np.ndarray) -> BedEstimate:
    return bed_reflectivity(
        down,
        pos.range_m,
        head_depth_m=pos.head_depth_m,
        sound_speed_m_s=pos.sound_speed_m_s,
        settings=pos.settings,
    )


def estimate(pos: Position) -> BedEstimate:
    """The package's reading of one position: ``bed_reflectivity`` with what the survey
    knows, after the survey's retake rule (:func:`~nimscore.semantic.protocol.retake_gain`:
    pings clipped at the first echo are taken again 6 dB lower, down to 0 dB; pings with
    no bed 6 dB higher, up to 24 dB)."""
    est, gain = _read(pos, pos.down), pos.gain_db
    tried = [gain]
    while pos.reping is not None and (nxt := retake_gain(est, gain, tried)) is not None:
        est, gain = _read(pos, pos.reping(nxt)), nxt
        tried.append(gain)
    return est


def estimate_once(pos: Position) -> BedEstimate:
    """The reading of the position's first pings, without the retake rule."""
    return _read(pos, pos.down)


@dataclass
class _Tally:
    confusion: dict[str, dict[str, int]] = field(
        default_factory=lambda: {t: dict.fromkeys(LABELS, 0) for t in TRUE_CLASSES}
    )


def score(
    positions: Sequence[Position],
    estimator: Callable[[Position], BedEstimate] = estimate,
) -> dict[str, object]:
    """Score an estimator against the positions' true R (module docstring for the rules).

    Returns
    -------
    dict
        ``n`` positions; ``n_saturated`` (flagged ``"saturated"``); ``bracket_n`` (the
        others) and ``bracket_share`` (share of them whose bracket holds the true
        ``20 log R``; NaN brackets are misses); ``correct_share`` and ``unknown_share``
        over all ``n``; ``labelled_correct_share`` over the positions not ``"unknown"``
        (the issue's "correct at >= 90 % of positions with <= 25 % unknown");
        ``no_multiple_share`` and ``no_bed_share`` (flags); ``confusion``,
        true physical class -> label -> count; ``by_bed``, the generator's bed name ->
        ``(positions, saturated, median of r_db - true 20 log R in dB over the unsaturated
        positions with a finite r_db, NaN if none)``: where the reading is biased.
    """
    n = len(positions)
    sat = inside = non_sat = correct = unknown = no_mult = no_bed = 0
    tally = _Tally()
    beds: dict[str, list[int]] = {}
    errors: dict[str, list[float]] = {}
    for pos in positions:
        est = estimator(pos)
        bed = beds.setdefault(pos.bed, [0, 0])
        bed[0] += 1
        bed[1] += "saturated" in est.flags
        if "saturated" not in est.flags and math.isfinite(est.r_db):
            errors.setdefault(pos.bed, []).append(est.r_db - pos.r_db)
        lab = label_sediment(est).label
        flags = est.flags
        no_mult += "no_multiple" in flags
        no_bed += "no_bed" in flags
        if "saturated" in flags:
            sat += 1
        else:
            non_sat += 1
            inside += bool(est.r_db_lo <= pos.r_db <= est.r_db_hi)  # NaN: False
        if lab == "unknown":
            unknown += 1
        elif set(lab.split("|")) & pos.true_classes:
            correct += 1
        tally.confusion["|".join(sorted(pos.true_classes, key=TRUE_CLASSES.index))][lab] += 1
    nan = math.nan
    return {
        "n": n,
        "n_saturated": sat,
        "bracket_n": non_sat,
        "bracket_share": inside / non_sat if non_sat else nan,
        "correct_share": correct / n if n else nan,
        "labelled_correct_share": correct / (n - unknown) if n > unknown else nan,
        "unknown_share": unknown / n if n else nan,
        "no_multiple_share": no_mult / n if n else nan,
        "no_bed_share": no_bed / n if n else nan,
        "confusion": tally.confusion,
        "by_bed": {
            b: (k, ks, float(np.median(errors[b])) if b in errors else nan)
            for b, (k, ks) in sorted(beds.items())
        },
    }


# --- calibration (the protocol of tests/test_label.py) --------------------------------------

#: The settings of every calibration site's pings.
CAL_SETTINGS = {"frequency_khz": 675, "pulse_us": 100, "range_m": 10, "start_gain_db": 4}
#: The hidden instrument offset (dB) added to every reading.
OFFSET_DB = 5.0
#: Pings per core position (the boat dwells over each core) and sites per curve point.
CAL_PINGS = 30
N_SITES = 12
_BEDS = {b.name: b for b in geoacoustic.BEDS_APL}
#: Table beds the cores are drawn from, per class.
PER_CLASS = {
    "hard": ("rock", "cobble", "sandy gravel"),
    "sand": ("coarse sand", "medium sand", "fine sand"),
    "soft": ("coarse silt", "silt", "clay"),
}
USER_WORD = {"hard": "rock", "sand": "sand", "soft": "mud"}


def calibration_site(
    seed: int, n_per_class: int, offset_db: float = OFFSET_DB
) -> tuple[list[BedEstimate], list[tuple[int, str]], list[str]]:
    """One site: estimates of ``n_per_class`` cores per class under one hidden instrument.

    Returns the estimates (biased by ``offset_db``), cores labelled with the bed's table
    name, and the class per position. Simulated data (the geoacoustic generator).
    """
    rng = np.random.default_rng(seed)
    inst = dataclasses.replace(
        geoacoustic.random_instrument(rng),
        alpha_db_m=float(rng.uniform(0.10, 0.14)),  # 675 kHz fresh water (sediment.md §4)
        gain_db=float(CAL_SETTINGS["start_gain_db"]),
        pulse_us=float(CAL_SETTINGS["pulse_us"]),
        frequency_khz=float(CAL_SETTINGS["frequency_khz"]),
    )
    settings = {**CAL_SETTINGS, "absorption_db_m": inst.tvg_alpha_db_m}
    ests, cores, classes = [], [], []
    for cls, names in PER_CLASS.items():
        for _ in range(n_per_class):
            name = names[int(rng.integers(len(names)))]
            sc = geoacoustic.random_scene(rng, bed=_BEDS[name], instrument=inst, depth_m=(1.5, 4.0))
            r_m = float(CAL_SETTINGS["range_m"])
            e = bed_reflectivity(
                geoacoustic.pings(sc, CAL_PINGS, r_m, N_SAMPLES, rng), r_m,
                head_depth_m=sc.head_depth_m, settings=settings,
            )  # fmt: skip
            e = dataclasses.replace(
                e, r_db=e.r_db + offset_db, r_db_lo=e.r_db_lo + offset_db,
                r_db_hi=e.r_db_hi + offset_db,
            )  # fmt: skip
            cores.append((len(ests), name))
            ests.append(e)
            classes.append(cls)
    return ests, cores, classes


def learning_curve(
    ns: Sequence[int] = (1, 3, 5), n_sites: int = N_SITES
) -> dict[int, dict[str, float]]:
    """Offset recovery per number of cores per class, over ``n_sites`` sites (seeds 0..).

    Per ``n``: ``rms``, ``max_abs``, ``median_abs`` of the recovered offset's error (dB),
    ``within_1db`` (share of sites), and ``loo`` (leave-one-out share of cores labelled right
    with the user words rock / sand / mud; ``loo_total`` cores).
    """
    out = {}
    for n in ns:
        errs, loo_c, loo_t = [], 0, 0
        for seed in range(n_sites):
            ests, cores, classes = calibration_site(seed, n)
            cal = SedimentCalibration.fit(ests, cores, settings=CAL_SETTINGS)
            errs.append(cal.offset_db - OFFSET_DB)
            words = [(i, USER_WORD[classes[i]]) for i, _ in cores]
            cw = SedimentCalibration.fit(ests, words, settings=CAL_SETTINGS)
            loo_c += cw.loo_correct
            loo_t += cw.loo_total
        a = np.abs(errs)
        out[n] = {
            "rms": float(np.sqrt(np.mean(np.square(errs)))),
            "max_abs": float(a.max()),
            "median_abs": float(np.median(a)),
            "within_1db": float(np.mean(a <= 1.0)),
            "loo": loo_c / max(loo_t, 1),
            "loo_total": float(loo_t),
        }
    return out


# --- the report -----------------------------------------------------------------------------


def _table(name: str, s: dict[str, object]) -> str:
    lines = [
        f"{name}: n={s['n']}  bracket holds true R {s['bracket_share']:.3f} "
        f"(of {s['bracket_n']} not saturated; {s['n_saturated']} saturated)  "
        f"correct {s['labelled_correct_share']:.3f} of labelled  unknown {s['unknown_share']:.3f}  "
        f"no_multiple {s['no_multiple_share']:.3f}  no_bed {s['no_bed_share']:.3f}",
        "  true \\ label " + "".join(f"{lab:>10}" for lab in LABELS),
    ]
    conf = s["confusion"]
    assert isinstance(conf, dict)
    for t in TRUE_CLASSES:
        row = conf[t]
        if sum(row.values()):
            lines.append(f"  {t:<12} " + "".join(f"{row[lab]:>10}" for lab in LABELS))
    by_bed = s["by_bed"]
    assert isinstance(by_bed, dict)
    lines.append(
        "  bed (positions/saturated, median r_db - true dB): "
        + "; ".join(f"{b} {k}/{ks} {e:+.1f}" for b, (k, ks, e) in by_bed.items())
    )
    return "\n".join(lines)


#: The source of the cross-generator spread: the new generator's two worlds pooled.
_NEW = ("geoacoustic-APL", "geoacoustic-JR")


def spread_points(
    scores: dict[str, dict[str, object]], key: str = "labelled_correct_share"
) -> float:
    """Max - min of ``key`` (points) over the three generators, the new one's worlds pooled."""
    new = float(np.mean([float(scores[k][key]) for k in _NEW]))  # type: ignore[arg-type]
    shares = [new, *(float(scores[k][key]) for k in ("EchoSynth", "AltEchoSynth"))]  # type: ignore[arg-type]
    return 100 * (max(shares) - min(shares))


def main(n: int = 150, seed: int = 0) -> None:
    """Print the per-generator tables and the calibration learning curve (simulated data)."""
    t0 = time.perf_counter()
    print(f"issue 14 acceptance harness (simulated data only), {n} positions per generator,")
    print(f"seed {seed}, {N_PINGS} pings x {N_SAMPLES} samples, water 1-10 m")
    for estimator, what in (
        (estimate, "with the retake rule"),
        (estimate_once, "pings as first taken"),
    ):
        print(f"--- random start gain 0-16 dB, {what}")
        scores = {}
        for name, make in GENERATORS.items():
            scores[name] = score(make(n, seed), estimator)
            print(_table(name, scores[name]))
        print(f"spread over the generators (geoacoustic APL+JR pooled, EchoSynth, AltEchoSynth): "
              f"correct of labelled {spread_points(scores):.1f} points, unknown "
              f"{spread_points(scores, 'unknown_share'):.1f} points")  # fmt: skip
    print(f"--- calibration (geoacoustic, {N_SITES} sites, one random instrument each at 4 dB, "
          f"{CAL_PINGS} pings per core, hidden +{OFFSET_DB:g} dB offset):")  # fmt: skip
    print("  cores/class   rms dB   max dB   median dB   within 1 dB   LOO (words)")
    for k, v in learning_curve().items():
        print(f"  {k:>11} {v['rms']:>8.2f} {v['max_abs']:>8.2f} {v['median_abs']:>11.2f} "
              f"{v['within_1db']:>13.2f} {v['loo']:>8.2f} of {v['loo_total']:.0f}")  # fmt: skip
    print(f"({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
