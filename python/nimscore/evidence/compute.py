"""The computations behind every accuracy figure the README quotes.

Each group (:data:`GROUPS`) returns its :class:`~nimscore.evidence.figures.Figure` s.
The requirements are read from the tests that assert them, so a figure and its test
cannot state different requirements.
"""

from __future__ import annotations

import itertools
import logging
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..echo import SCANNING_HEAD_PARAMS, EchoProcessor
from .bottom import bottom
from .figures import Figure, Timing, checkout_root, requirement, test_module

__all__ = [
    "GROUPS",
    "HANSE_GRID",
    "LAKE_SEEDS",
    "agreement",
    "choose_on",
    "grid_agreement",
    "hanse_two_fold",
    "lake_agreement",
    "lake_pings",
]

log = logging.getLogger(__name__)

Group = Callable[[list[Timing]], list[Figure]]


def _rate(
    name: str, title: str, k: int, n: int, label: str, req: str | None = None, **kw: Any
) -> Figure:
    return Figure(name, title, k / n if n else float("nan"), "%", label, k, n, req, **kw)


def _ge(x: float) -> str:
    return f">= {100 * x:g}%"


# --- the real recordings ------------------------------------------------------------------


def _recording(name: str) -> Any:
    from ..io import read_852

    return read_852(checkout_root() / "tests" / "data" / "real" / name)


CIDCO = "cidco-2016-11-18-echosounder.852"
HANSE = "hanse2012-scanningsonar.852"


def agreement(
    rec: Any, mode: str = "robust", tol_m: float | None = None, **params: Any
) -> tuple[np.ndarray, np.ndarray, Any]:
    """Per ping: agrees with the device's range, has one; and the batch.

    Agreement is within ``tol_m`` (default max(10 cm, 2 samples)), inclusive.
    """
    proc = EchoProcessor(float(rec.range_m[0]), rec.n_samples, mode=mode, **params)
    batch = proc.process_batch(rec.echoes)
    device = rec.profile_range_m
    has = ~np.isnan(device)
    tol = (max(0.10, 2 * proc.resolution_m) if tol_m is None else tol_m) + 1e-9
    ok = np.abs(batch.range_m - device) <= tol  # NaN compares False
    return ok, has, batch


def cidco(timings: list[Timing]) -> list[Figure]:
    """The CIDCO echo sounder against the bottom it reports itself."""
    rec = _recording(CIDCO)
    src = "tests/test_real_data.py"
    data = f"real: {CIDCO} (917 pings, 10 m, 500 samples), the device's own bottom (452 pings)"
    ok, has, batch = agreement(rec)
    n = int(has.sum())
    out = [
        _rate(
            "cidco.robust",
            "CIDCO, robust mode vs the device's bottom (within max(10 cm, 2 samples))",
            int(ok[has].sum()),
            n,
            "fitted on the same data",
            _ge(requirement("test_real_data", "CIDCO_ROBUST_MIN")),
            source=src,
            data=data + "; the robust constants were chosen on this recording",
        ),
    ]
    ok_s, _, _ = agreement(rec, "seed")
    out.append(
        _rate(
            "cidco.seed",
            "CIDCO, the seed's pipeline, same test",
            int(ok_s[has].sum()),
            n,
            "real",
            f"< {100 * requirement('test_real_data', 'CIDCO_SEED_MAX'):g}%",
            source=src,
            data=data,
        )
    )
    dev = rec.profile_range_m
    proc = EchoProcessor(float(rec.range_m[0]), rec.n_samples)
    tol = max(0.10, 2 * proc.resolution_m) + 1e-9
    guided = proc.process_batch(rec.echoes, expected_m=dev)
    ok_g = np.abs(guided.range_m - dev) <= tol
    out.append(
        _rate(
            "cidco.expected_device",
            "CIDCO, expected range = the device's own bottom",
            int(ok_g[has].sum()),
            n,
            "real",
            ">= robust mode without it",
            source=src,
            data=data,
        )
    )
    prev = np.concatenate([[np.nan], batch.range_m[:-1]])
    ok_p = np.abs(proc.process_batch(rec.echoes, expected_m=prev).range_m - dev) <= tol
    out.append(
        _rate(
            "cidco.expected_previous",
            "CIDCO, expected range = the previous ping's range",
            int(ok_p[has].sum()),
            n,
            "real",
            source="nimscore.evidence",
            data=data,
        )
    )
    none = ~has
    reports = ~np.isnan(batch.range_m[none])
    out.append(
        _rate(
            "cidco.reports_where_device_does_not",
            "CIDCO, pings without a device bottom where robust mode reports one (false bottoms)",
            int(reports.sum()),
            int(none.sum()),
            "fitted on the same data",
            f"<= {100 * requirement('test_no_bottom', 'CIDCO_FALSE_BOTTOMS_MAX'):g}%",
            source="tests/test_no_bottom.py",
            data=data + "; bed_ring_rel was chosen on this recording",
        )
    )
    for name, m in (("without_device", none), ("with_device", has)):
        what = name.replace("_", " a ")
        out.append(
            Figure(
                f"cidco.confidence_{name}",
                f"CIDCO, mean robust confidence, pings {what} bottom",
                float(np.nanmean(batch.confidence[m])),
                "",
                "real",
                requirement="without < with" if name == "with_device" else None,
                source=src,
                data=data,
                extra={"digits": 2},
            )
        )
    return out


#: The grid the two-fold HANSE estimate chooses from: every combination of these
#: robust-mode parameters (the defaults and SCANNING_HEAD_PARAMS' values among them).
HANSE_GRID: dict[str, tuple[float, ...]] = {
    "lam": (0.1, 0.3, 1.0, 3.0),
    "edge_frac": (0.5, 0.7, 0.8, 0.9),
    "k_sigma": (3.0, 4.5, 6.0),
    "max_blank": (0.03, 0.06),
}


#: The scanning head's own level (``first_level``, SCANNING_HEAD_PARAMS' value among
#: them), chosen on one half of HANSE and scored on the other.
HEAD_LEVEL_GRID: dict[str, tuple[float, ...]] = {
    "first_level": tuple(float(v) for v in sorted({*range(40, 126, 5), 88, 89, 91, 92})),
}


def _grid(grid: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    return [dict(zip(grid, vals, strict=True)) for vals in itertools.product(*grid.values())]


def grid_agreement(
    rec: Any, grid: Mapping[str, Sequence[float]] = HANSE_GRID
) -> list[tuple[dict[str, float], np.ndarray]]:
    """Per grid point: its parameters and, per ping, agreement within 2 samples.

    Pings are processed one by one (a batch is the pings' results side by side), so
    this computes nothing a choice on one half could learn from the other.
    """
    res = rec.range_m[0] / rec.n_samples
    out = []
    for params in _grid(grid):
        ok, has, _ = agreement(rec, "robust", 2 * res, **params)
        out.append((params, ok & has))
    return out


def choose_on(points: list[tuple[dict[str, float], np.ndarray]], train: np.ndarray) -> int:
    """The index of the grid point agreeing on the most pings in ``train`` (first of ties)."""
    scores = [int(ok[train].sum()) for _, ok in points]
    return scores.index(max(scores))


def hanse_two_fold(
    rec: Any, points: list[tuple[dict[str, float], np.ndarray]] | None = None
) -> list[tuple[dict[str, float], int, int]]:
    """Two-fold held-out estimate: choose on one half of the pings, score on the other.

    The halves are the first and second half of the recording in time. Returns, per
    scored half (first, second), the parameters chosen on the other half and ``k``,
    ``n`` on the scored one. ``points``: :func:`grid_agreement` of ``rec``, if known.
    """
    points = grid_agreement(rec) if points is None else points
    first = np.arange(len(rec)) < len(rec) // 2
    has = ~np.isnan(rec.profile_range_m)
    out = []
    for scored in (first, ~first):
        params, ok = points[choose_on(points, ~scored & has)]
        out.append((params, int(ok[scored & has].sum()), int((scored & has).sum())))
    return out


def hanse(timings: list[Timing]) -> list[Figure]:
    """The HANSE scanning head against its profile range (first strong echo)."""
    rec = _recording(HANSE)
    src = "tests/test_real_data.py"
    data = f"real: {HANSE} (1744 pings, 30 m, 252 samples), the head's profile range"
    tol = 2 * rec.range_m[0] / rec.n_samples
    out = []
    for name, title, mode, params, label, const in (
        (
            "hanse.defaults",
            "HANSE, robust defaults, within 2 samples",
            "robust",
            {},
            "real",
            "HANSE_DEFAULTS_MIN",
        ),
        ("hanse.seed", "HANSE, the seed's pipeline, within 2 samples", "seed", {}, "real", None),
        (
            "hanse.preset",
            "HANSE, the head's own target (SCANNING_HEAD_PARAMS, no flag), within 2 samples",
            "robust",
            SCANNING_HEAD_PARAMS,
            "fitted on the same data",
            "HANSE_PRESET_MIN",
        ),
    ):
        ok, has, _ = agreement(rec, mode, tol_m=tol, **params)
        req = _ge(requirement("test_real_data", const)) if const else None
        extra = "; SCANNING_HEAD_PARAMS were chosen on this recording" if params else ""
        out.append(
            _rate(
                name,
                title,
                int(ok[has].sum()),
                int(has.sum()),
                label,
                req,
                source=src,
                data=data + extra,
            )
        )
    for key, grid, what, const in (
        ("", HANSE_GRID, "parameters", "HANSE_HELD_OUT_MIN"),
        ("level_", HEAD_LEVEL_GRID, "the head's level", "HANSE_LEVEL_HELD_OUT_MIN"),
    ):
        t0 = time.perf_counter()
        folds = hanse_two_fold(rec, grid_agreement(rec, grid))
        timings.append(Timing(f"hanse.two_fold {what}", time.perf_counter() - t0))
        req = _ge(requirement("test_real_data", const))
        for i, (chosen, k, n) in enumerate(folds):
            which = ("first", "second")[i]
            other = ("second", "first")[i]
            out.append(
                _rate(
                    f"hanse.held_out_{key}{which}_half",
                    f"HANSE, {what} chosen on the {other} half, scored on the {which}",
                    k,
                    n,
                    "held out",
                    req,
                    source=src,
                    data=(
                        f"real: {HANSE}; a grid search over {len(_grid(grid))} parameter "
                        f"sets on the {other} half of the pings (in time) chose {chosen}; "
                        f"scored on the {which} half, which the choice never saw"
                    ),
                    extra={"chosen": chosen},
                )
            )
    return out


# --- the simulated lake -------------------------------------------------------------------

#: The simulated lake's seeds: seed s is World.lake(seed=s) pinged by EchoSynth(seed=s) at
#: 200 places drawn by default_rng(123 + s) (seed 0 is the original single-seed check).
LAKE_SEEDS = tuple(range(6))


def lake_pings(seed: int, n: int = 200) -> list[Any]:
    """``n`` pings at random places along the lake: train 0, 10 m, sway 2 deg, z = 6 cm.

    Synthesised in the order the places were drawn, returned in the order a survey along
    the lake takes them (by place): a batch's rows are pings in the order taken, which
    robust mode's support rule relies on (docs/no-bottom.md).
    """
    from ..sim import EchoSynth, Pose, World

    synth = EchoSynth(World.lake(seed=seed), seed=seed)
    xs = np.random.default_rng(123 + seed).uniform(0.0, 70.0, n)
    pings = [
        synth.ping(Pose(float(x), 0.0, 0.06), train_deg=0, range_m=10, sway_deg=2.0) for x in xs
    ]
    return [pings[i] for i in np.argsort(xs, kind="stable")]


def lake_agreement(pings: Sequence[Any], mode: str = "robust") -> tuple[int, int]:
    """``k`` of ``n`` pings within max(10 cm, 2 samples) of the simulator's true range."""
    proc = EchoProcessor(10.0, 500, mode=mode)
    got = proc.process_batch(np.array([p.echo for p in pings])).range_m
    truth = np.array([p.true_range_m for p in pings])
    tol = max(0.10, 2 * proc.resolution_m) + 1e-9
    return int(np.sum(np.abs(got - truth) <= tol)), len(pings)


def lake(timings: list[Timing]) -> list[Figure]:
    """Robust and seed mode on the simulated lake, over :data:`LAKE_SEEDS`."""
    robust, seed = [], []
    for s in LAKE_SEEDS:
        pings = lake_pings(s)
        robust.append(lake_agreement(pings))
        seed.append(lake_agreement(pings, "seed"))
    shares = [k / n for k, n in robust]
    src = "tests/test_sim.py"
    data = (
        f"simulated: nimscore.sim lake, seeds {LAKE_SEEDS[0]}-{LAKE_SEEDS[-1]}, 200 random "
        "pings each, one batch along the lake, against the simulator's true range"
    )
    per = requirement("test_sim", "LAKE_ROBUST_MIN_PER_SEED")
    mean = requirement("test_sim", "LAKE_ROBUST_MIN_MEAN")
    k = sum(k for k, _ in robust)
    n = sum(n for _, n in robust)
    return [
        Figure(
            "lake.robust_mean",
            "simulated lake, robust mode, mean over seeds",
            float(np.mean(shares)),
            "%",
            "simulated",
            k,
            n,
            _ge(mean),
            src,
            data,
        ),
        Figure(
            "lake.robust_min",
            "simulated lake, robust mode, lowest seed",
            min(shares),
            "%",
            "simulated",
            *min(robust, key=lambda r: r[0] / r[1]),
            _ge(per),
            src,
            data,
        ),
        Figure(
            "lake.robust_max",
            "simulated lake, robust mode, highest seed",
            max(shares),
            "%",
            "simulated",
            *max(robust, key=lambda r: r[0] / r[1]),
            None,
            src,
            data,
        ),
        _rate(
            "lake.seed",
            "simulated lake, the seed's pipeline, all seeds",
            sum(k for k, _ in seed),
            n,
            "simulated",
            "< robust - 50 points",
            source=src,
            data=data,
        ),
    ]


# --- the survey ---------------------------------------------------------------------------


def survey(timings: list[Timing]) -> list[Figure]:
    """The simulated survey: the lake's depth profile and sediment labels over seeds."""
    from ..cli.survey import run_survey

    seeds = tuple(int(s) for s in requirement_seq("test_survey", "SURVEY_SEEDS"))
    within_min = requirement("test_survey", "DEPTH_WITHIN_10CM_MIN")
    src = "tests/test_survey.py"
    out = []
    k = n = 0
    rms, worst, sloped, unknown, labelled, agree = [], [], 0, 0, 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for s in seeds:
            t0 = time.perf_counter()
            summ = run_survey(
                Path(tmp) / f"lake{s}", seed=s, scan=False, plots=False, progress=False
            )
            timings.append(Timing(f"survey lake seed {s}", time.perf_counter() - t0))
            d = summ["depth"]
            k += round(d["within_10cm"] * d["positions"])
            n += d["positions"]
            rms.append(d["rms_error_m"])
            worst.append(d["max_abs_error_m"])
            sed = summ["sediment"]
            sloped += sed["flags"].get("sloped", 0)
            unknown += sed["unknown"]
            lab = sed["positions"] - sed["unknown"]
            labelled += lab
            agree += round(sed["agreement_where_labelled"] * lab) if lab else 0
    seed_list = ", ".join(map(str, seeds))
    data = f"simulated: nimscore survey on the lake, seeds {seed_list}, 36 positions each"
    out += [
        _rate(
            "survey.depth_within_10cm",
            "lake depth profile, positions within 10 cm",
            k,
            n,
            "simulated",
            _ge(within_min),
            source=src,
            data=data,
        ),
        Figure(
            "survey.depth_rms_cm",
            "lake depth profile, RMS error (mean over seeds)",
            100 * float(np.mean(rms)),
            "cm",
            "simulated",
            None,
            None,
            f"< {100 * requirement('test_survey', 'DEPTH_RMS_MAX_M'):g} cm on every seed",
            src,
            data,
        ),
        Figure(
            "survey.depth_max_cm",
            "lake depth profile, largest error (all seeds)",
            100 * max(worst),
            "cm",
            "simulated",
            None,
            None,
            None,
            src,
            data,
        ),
        _rate(
            "survey.sediment_sloped",
            "lake survey, positions flagged sloped",
            sloped,
            n,
            "simulated",
            source="nimscore survey",
            data=data,
        ),
        _rate(
            "survey.sediment_unknown",
            "lake survey, positions labelled unknown",
            unknown,
            n,
            "simulated",
            source="nimscore survey",
            data=data,
        ),
        _rate(
            "survey.sediment_labelled_right",
            "lake survey, labelled positions of the true class",
            agree,
            labelled,
            "simulated",
            source="nimscore survey",
            data=data,
        ),
    ]
    return out


def pool(timings: list[Timing]) -> list[Figure]:
    """The simulated pool survey's map: recall of each object, the removed case (one seed)."""
    from ..cli.survey import run_survey

    recall_min = requirement("test_survey", "POOL_RECALL_MIN")
    src = "tests/test_survey.py"
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        # The pool at 1000x simulated speed: the same figures as at 50x (the survey's
        # default), in a third less time.
        pool = run_survey(
            Path(tmp) / "pool", world="pool", speed=1000.0, plots=False, progress=False
        )
        timings.append(Timing("survey pool", time.perf_counter() - t0))
    pdata = (
        "simulated: nimscore survey --world pool (seed 0, x 0.5-4 m), first scan, cells "
        "with count >= 2 (tests/test_survey.py asserts the requirement on a shorter run, "
        "x 0.9-2.3 m: the large case, small case 1 and the bottle)"
    )
    for row in pool["recall"]:
        v = row.get("scan 1, count >= 2")
        if v is None or not np.isfinite(v):
            continue
        out.append(
            Figure(
                f"pool.recall.{row['object'].replace(' ', '_')}",
                f"pool, first scan, share of the {row['object']}'s upper surface in the map",
                float(v),
                "%",
                "simulated",
                None,
                None,
                _ge(recall_min),
                src,
                pdata,
            )
        )
    first, second = pool["scans"]
    out.append(
        Figure(
            "pool.removed_case_max_count",
            "pool, the removed case's highest count, scan 2",
            float(second["removed_object_max_count"]),
            "",
            "simulated",
            None,
            None,
            f"< 2 (scan 1: {first['removed_object_max_count']})",
            src,
            pdata,
        )
    )
    return out


def requirement_seq(module: str, constant: str) -> Iterable[Any]:
    """A sequence a test states (its seeds, say), read from the test module."""
    return tuple(getattr(test_module(module), constant))


# --- localization -------------------------------------------------------------------------


def localization(timings: list[Timing]) -> list[Figure]:
    """Hall/Gray-code decoding per speed, with and without the controller's speed."""
    from ..localization import CableLayout, HallDecoder
    from ..sim.cable import simulate_cable

    tl = test_module("test_localization")
    layout = CableLayout(30.0, 2.0)
    src = "tests/test_localization.py"
    out = []
    speeds, seeds = tuple(tl.SPEEDS), tuple(tl.SEEDS)
    sdata = f"seeds {', '.join(map(str, seeds))}"
    for speed in speeds:
        k = n = 0
        for gap, seed in itertools.product((0.0, tl.OFFSET), seeds):
            legs = [(29.5, speed), (-0.5, speed)]
            run = simulate_cable(layout, legs, start_m=-0.5, seed=seed, sensor_gap_m=gap)
            dets = tl._feed(
                HallDecoder(layout, sensor_gap_m=gap), run, run.commanded_mps, seed=int(speed * 100)
            )
            passes = Counter(tl._passes(layout, run))
            got = Counter((d.position_m, d.direction) for d in dets)
            k += sum((passes & got).values())
            n += sum(passes.values())
        out.append(
            _rate(
                f"localization.decoded_{speed:g}",
                f"marker passes decoded at {speed:g} m/s "
                "(speed from the controller; both housings, both directions)",
                k,
                n,
                "simulated",
                ">= 100%",
                source=src,
                data=f"simulated: nimscore.sim.cable, 30 m Gray-coded cable (15 markers), "
                f"200 Hz with noise, out and back, {sdata}",
            )
        )
    est_min = requirement("test_localization", "ESTIMATED_SPEED_MIN")
    for speed in speeds:
        per_seed = []
        for seed in seeds:
            legs = [(29.5, speed), (-0.5, speed)]
            run = simulate_cable(layout, legs, start_m=-0.5, seed=seed, sensor_gap_m=tl.OFFSET)
            dets = tl._feed(HallDecoder(layout, sensor_gap_m=tl.OFFSET), run, None)
            per_seed.append(
                int(sum(abs(run.position_at(d.time) - d.position_m) < 0.01 for d in dets))
            )
        n_one = 2 * len(layout)
        out.append(
            _rate(
                f"localization.estimated_speed_{speed:g}",
                f"marker passes right within 1 cm at {speed:g} m/s, speed estimated from "
                f"the sensors' lag (offset housing; worst seed {min(per_seed)}/{n_one})",
                sum(per_seed),
                n_one * len(seeds),
                "simulated",
                _ge(est_min),
                source=src,
                data=f"simulated: nimscore.sim.cable, 30 m Gray-coded cable (15 markers), "
                f"sensors 4 cm apart, out and back, {sdata}",
                extra={"per_seed": per_seed},
            )
        )
    from ..sim.calibration import run_calibration

    with tempfile.TemporaryDirectory() as tmp:
        cal = run_calibration(
            tmp, length_m=70.0, spacing_m=5.0, speed_mps=0.2, slip_m=0.3, power_loss=True, seed=0
        )
    cdata = "simulated: nimscore calibrate (70 m, markers every 5 m, 0.2 m/s, 0.3 m slip, seed 0)"
    out += [
        Figure(
            "calibration.ticks_per_metre",
            "ticks per metre fitted (true 1000)",
            float(cal["ticks_per_metre"]),
            "",
            "simulated",
            None,
            None,
            "within 0.5%",
            "tests/test_calibrate.py",
            cdata,
            {"digits": 2},
        ),
        Figure(
            "calibration.slip_ticks",
            "0.3 m slip found as a step of (ticks)",
            float(cal["slip_ticks"][0]) if cal["slip_ticks"] else float("nan"),
            "",
            "simulated",
            None,
            None,
            "300 +- 10 ticks",
            "tests/test_calibrate.py",
            cdata,
        ),
        Figure(
            "calibration.power_loss_error_mm",
            "position error after the power loss",
            1000 * float(cal["recovered_error_m"]),
            "mm",
            "simulated",
            None,
            None,
            "< 20 mm",
            "tests/test_calibrate.py",
            cdata,
        ),
    ]
    return out


# --- no bottom ----------------------------------------------------------------------------


def _bed_rates(
    key: str,
    what: str,
    c: Mapping[str, int],
    req_found: str,
    req_false: str,
    source: str,
    data: str,
) -> list[Figure]:
    """Beds in reach found, and beds reported beyond reach, of one no-bottom scenario."""
    return [
        _rate(
            f"nobottom.{key}_agreement",
            f"{what}, beds in reach found within max(10 cm, 2 samples)",
            c["agree"],
            c["inreach"],
            "simulated",
            req_found,
            source=source,
            data=data,
        ),
        _rate(
            f"nobottom.{key}_false",
            f"{what}, beds beyond reach where a bed is reported",
            c["false"],
            c["beyond"],
            "simulated",
            req_false,
            source=source,
            data=data,
        ),
    ]


def nobottom(timings: list[Timing]) -> list[Figure]:
    """The no-bottom decision on the simulated lake and on the physical generator."""
    sim = test_module("test_no_bottom_sim")
    phys = test_module("test_no_bottom_physical")
    out = []
    for seeds, label, req_found in (
        (sim.SEEDS, "seeds 0-3", _ge(sim.MIN_AGREEMENT)),
        (sim.MORE_SEEDS, "seeds 4-7", _ge(sim.MIN_AGREEMENT_MORE_SEEDS)),
    ):
        t0 = time.perf_counter()
        c: Counter[str] = Counter()
        for s in seeds:
            c.update(sim.score(sim.scenario(s)))
        timings.append(Timing(f"no-bottom simulated lake, {label}", time.perf_counter() - t0))
        data = (
            f"simulated: nimscore.sim lake, {label}, {sim.POSITIONS} random positions each "
            f"at {' and '.join(map(str, sim.RANGES))} m, bubble_prob {sim.BUBBLE_PROB}, each "
            "setting's pings one batch along the lake; the support rule's parameters were "
            "chosen with seeds 0-7 in view"
        )
        key = "lake_" + label.replace(" ", "").replace("-", "_")
        out += _bed_rates(
            key,
            f"simulated lake ({label})",
            c,
            req_found,
            f"<= {100 * sim.MAX_FALSE:g}%",
            "tests/test_no_bottom_sim.py",
            data,
        )
    t0 = time.perf_counter()
    counts = phys.score(phys.scenes())
    timings.append(Timing("no-bottom physical generator", time.perf_counter() - t0))
    data = (
        f"simulated, independent generator (tests/support/geoacoustic.py): {phys.SCENES} "
        f"scenes, {phys.PINGS} pings each, ring-down at the real head's level; not used to "
        "choose the per-ping rules, in view when the support rule was chosen"
    )
    out += _bed_rates(
        "physical",
        "physical generator",
        counts,
        _ge(phys.MIN_AGREEMENT),
        f"<= {100 * phys.MAX_FALSE:g}%",
        "tests/test_no_bottom_physical.py",
        data,
    )
    return out


# --- sediment -----------------------------------------------------------------------------


def sediment(timings: list[Timing]) -> list[Figure]:
    """The bed's reflectivity and labels on the three generators (``sediment_eval``)."""
    se = test_module("support.sediment_eval")
    tr = test_module("test_sediment_transfer")
    src = "tests/test_sediment_transfer.py"
    out = []
    scores = {}
    for name in se.GENERATORS:
        t0 = time.perf_counter()
        s = scores[name] = se.score(se.GENERATORS[name](tr.N_POSITIONS, tr.SEED))
        timings.append(Timing(f"sediment {name}", time.perf_counter() - t0))
        data = (
            f"simulated: {name}, {tr.N_POSITIONS} positions, seed {tr.SEED}, random "
            "instrument per position; method choices made looking at it, not held out"
        )
        new = name in tr.NEW
        out += [
            Figure(
                f"sediment.{name}.bracket",
                f"{name}: bracket holds the true R (not saturated)",
                float(s["bracket_share"]),
                "%",
                "simulated",
                round(float(s["bracket_share"]) * int(s["bracket_n"])),
                int(s["bracket_n"]),
                _ge(tr.BRACKET_MIN) if new else None,
                src,
                data,
            ),
            Figure(
                f"sediment.{name}.labels_right",
                f"{name}: labels right, of labelled",
                float(s["labelled_correct_share"]),
                "%",
                "simulated",
                None,
                None,
                _ge(tr.CORRECT_MIN) if new else f"within {tr.SPREAD_MAX_POINTS:g} points",
                src,
                data,
            ),
            Figure(
                f"sediment.{name}.unknown",
                f"{name}: positions unknown",
                float(s["unknown_share"]),
                "%",
                "simulated",
                round(float(s["unknown_share"]) * int(s["n"])),
                int(s["n"]),
                f"<= {100 * tr.UNKNOWN_MAX:g}%"
                if new
                else f"within {tr.SPREAD_MAX_POINTS:g} points",
                src,
                data,
            ),
        ]
    sdata = (
        f"simulated: the three generators (the new one's APL and J&R worlds pooled), "
        f"{tr.N_POSITIONS} positions each, seed {tr.SEED}"
    )
    for key, what in (("labelled_correct_share", "labels right"), ("unknown_share", "unknown")):
        out.append(
            Figure(
                f"sediment.spread.{key}",
                f"spread over the generators (max - min), {what}",
                float(se.spread_points(scores, key)),
                "points",
                "simulated",
                requirement=f"<= {tr.SPREAD_MAX_POINTS:g} points",
                source=src,
                data=sdata,
            )
        )
    t0 = time.perf_counter()
    curve = se.learning_curve()
    timings.append(Timing("sediment calibration curve", time.perf_counter() - t0))
    for cores, v in curve.items():
        data = (
            f"simulated: geoacoustic generator, {se.N_SITES} sites, hidden "
            f"+{se.OFFSET_DB:g} dB offset, {cores} cores per class; each site's offset is "
            "fitted on its own cores"
        )
        out.append(
            Figure(
                f"calibration_offset.{cores}_cores.rms_db",
                f"site calibration, {cores} cores per class: rms offset error",
                v["rms"],
                "dB",
                "simulated",
                None,
                None,
                f"<= {tr.OFFSET_RMS_MAX_DB:g} dB" if cores == 3 else None,
                src,
                data,
                {"digits": 2},
            )
        )
        out.append(
            Figure(
                f"calibration_offset.{cores}_cores.max_db",
                f"site calibration, {cores} cores per class: largest offset error",
                v["max_abs"],
                "dB",
                "simulated",
                source=src,
                data=data,
                extra={"digits": 2},
            )
        )
        out.append(
            _rate(
                f"calibration_offset.{cores}_cores.within_1db",
                f"site calibration, {cores} cores per class: sites within 1 dB",
                round(v["within_1db"] * se.N_SITES),
                se.N_SITES,
                "simulated",
                source=src,
                data=data,
            )
        )
    return out


#: Every group of figures, in the order they are rendered.
GROUPS: dict[str, Group] = {
    "cidco": cidco,
    "hanse": hanse,
    "lake": lake,
    "survey": survey,
    "nobottom": nobottom,
    "bottom": bottom,
    "pool": pool,
    "localization": localization,
    "sediment": sediment,
}
