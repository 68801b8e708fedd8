"""Spec vectors for the Rust echo core's unit tests, computed by the NumPy reference.

The Rust crate's own tests (``cargo test --lib -- echo::``) are all the mutation job
runs against a Rust mutant: the Python parity tests (Rust vs ``nimscore.reference``)
need a wheel built per mutant. This script carries the reference's answers into the
crate instead: it runs ``nimscore.reference.robust`` (``robust_process``,
``robust_batch``, ``noise_floor``, ``normalize_gain``, ``isolated``,
``shortfall_db``), ``nimscore.reference.processor.robust_estimate`` and
``nimscore.reference.cluster.cluster_1d`` on

(a) a sample of real pings of the two vendored recordings (``tests/data/real/*.852``,
    read with :func:`nimscore.io.read_852`), at their recorded start gain and re-gained
    by +/- 10 dB (the echo re-digitised as the head would have at that gain: scaled,
    rounded, clipped to 0..127, and the new gain given: a metamorphic change);
(b) simulated pings (:mod:`nimscore.sim`: the lake with bubble clouds, a rock tank at
    high gain whose median is echo);
(c) hand-built edge cases (pings of 1-3 samples, flat and saturated pings, plateaus at
    full scale, a bed at the last sample, multiples, ties, float echoes) and seeded
    random pings and inputs,

and writes what goes in and what comes out to ``rust/src/echo/testdata/``:

- ``robust_vectors.txt``: the parameter sets (every field of ``RobustParams``), the
  echoes, and per ping / batch the reference's outputs;
- ``cluster_vectors.txt``: ``cluster_1d`` labels and ``robust_estimate`` results.

``rust/src/echo/spec_tests.rs`` reads both with ``include_str!`` and checks the Rust
functions against them (integers exactly; floats within the parity tests'
``rel 1e-9, abs 1e-12``). The vectors come from the reference, never from Rust: when
the two disagree, the reference's docstring decides which one is wrong.

Regenerate (deterministic: fixed seeds, the same files byte for byte on a re-run)::

    PYTHONPATH=python python tools/make_rust_spec_vectors.py

The text format, one record per line, tokens separated by single spaces (``#`` starts a
comment line; ``-`` is "none"; floats are Python's ``repr``, which Rust's ``parse``
reads back to the same bits):

``robust_vectors.txt``

- ``params NAME key=value ...``: a parameter set, every field (ints without a point,
  ``none`` for None);
- ``echo ID u8 N HEX`` (N bytes, two hex digits each) or ``echo ID f64 N v1 .. vN``;
- ``noise ID MIN_SIGMA Q25 SIGMA SIGMA_LOW``: ``noise_floor`` of echo ID;
- ``gain ID GAIN_DB REF_GAIN_DB FULL_SCALE v1 .. vN``: ``normalize_gain`` of echo ID;
- ``ping ID PARAMS GAIN EXPECTED INDEX PEAK CONFIDENCE FLOOR SIGMA BLANK REJECTED
  REASON NEEDS maxima K m1 .. mK cands C (EDGE COST CONFIDENCE NEEDS) x C``: one
  ``robust_process(echo, replace(params, expected=EXPECTED), GAIN)``; REASON is the
  code (0 bed, 1 no-echo, 2 weak, 3 isolated), NEEDS 0/1;
- ``batch NAME PARAMS RANGE_M LAG ROWS`` then the lines ``rows ID ..``, ``gains G .. |
  -``, ``expected E .. | -`` (samples, ``nan``: none for that row), ``index ..``,
  ``confidence ..``, ``rejected ..``, ``reason ..``, ``offsets ..``, ``maxima ..``,
  ``estimate LEVEL MEDIAN CONFIDENCE SUPPORT`` (``robust_estimate`` of the batch's
  index and confidence) and ``end``: ``robust_batch`` with resolution ``RANGE_M /
  N``;
- ``isolated PINGS WINDOW N index.. needs.. out..`` (needs, out as 0/1);
- ``shortfall BED_LEVEL STRENGTH CAP OUT``;
- ``track PARAMS RESOLUTION LAG ROWS (INDEX FIXED K (EDGE COST) x K) x ROWS out
  INDEX ..``: ``track_batch`` of rows with these candidates, each row's index after it.

``cluster_vectors.txt``

- ``cluster LEVEL N v1 .. vN l1 .. lN``: ``cluster_1d`` labels;
- ``estimate LEVEL N i1 .. iN c1 .. cN MEDIAN CONFIDENCE SUPPORT``: ``robust_estimate``
  (MEDIAN ``nan`` and SUPPORT 0: none).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from nimscore.io import read_852  # noqa: E402
from nimscore.reference.cluster import cluster_1d  # noqa: E402
from nimscore.reference.processor import robust_estimate  # noqa: E402
from nimscore.reference.robust import (  # noqa: E402
    RobustParams,
    RobustPing,
    isolated,
    noise_floor,
    normalize_gain,
    robust_batch,
    robust_process,
    shortfall_db,
    track_batch,
)

OUT = ROOT / "rust" / "src" / "echo" / "testdata"
REAL = ROOT / "tests" / "data" / "real"
ECHOSOUNDER = REAL / "cidco-2016-11-18-echosounder.852"
SCANNING = REAL / "hanse2012-scanningsonar.852"
REASONS = {"": 0, "no-echo": 1, "weak": 2, "isolated": 3}
#: Real pings taken from each recording (evenly spread).
REAL_PINGS = 24
#: The metamorphic re-gains, dB.
REGAIN_DB = (10.0, -10.0)

#: The parameter sets; each is written in full (every field of RobustParams).
PARAMS: dict[str, RobustParams] = {
    "default": RobustParams(),
    # Every constant moved, so each one's use shows in the outputs.
    "alt1": RobustParams(
        lam=1.5,
        k_sigma=4.0,
        min_sigma=1.5,
        min_excess=5.0,
        ring_k_sigma=2.0,
        ring_min_excess=3.0,
        gap=5,
        max_blank=0.1,
        nn_window=5.0,
        mr_window=3.0,
        mr_rel=0.8,
        max_multiple=3,
        first_rel=0.7,
        edge_window=8,
        edge_frac=0.6,
        snr_full=20.0,
        peak_rel=0.2,
        er_window=15.0,
        bed_ring_rel=1.2,
        bed_top_rel=0.9,
        bed_min_excess=10.0,
        bed_tail_rel=0.15,
        bed_tail_start=2,
        bed_tail_len=10,
        bed_support_rel=2.0,
        bed_support_pings=2,
        bed_support_window=10.0,
        track_switch_db=5.0,
        track_jump_db_per_m=20.0,
        track_alt_db=6.0,
        track_cap_db=8.0,
        ref_gain_db=10.0,
        full_scale=120.0,
    ),
    # The rules at their edges: one-sample gaps, no multiples, no edge walk, ...
    "alt2": RobustParams(
        gap=1,
        max_blank=0.25,
        nn_window=0.0,
        mr_window=0.0,
        max_multiple=1,
        first_rel=1.0,
        edge_window=0,
        edge_frac=1.0,
        snr_full=1.0,
        peak_rel=0.0,
        bed_ring_rel=0.0,
        bed_tail_rel=0.0,
        bed_min_excess=30.0,
        bed_support_rel=0.0,
        track_keep_db=6.0,
    ),
    # ... and near their other edges: nearly everything passes, the edge walks far back.
    "alt3": RobustParams(
        lam=10.0,
        k_sigma=0.0,
        min_sigma=0.01,
        min_excess=0.0,
        ring_k_sigma=0.0,
        ring_min_excess=0.0,
        max_blank=1.0,
        mr_rel=0.0,
        first_rel=0.05,
        edge_frac=0.05,
        edge_window=40,
        peak_rel=1.0,
        bed_top_rel=0.0,
        bed_tail_rel=0.5,
        bed_tail_start=0,
        bed_tail_len=1,
        track_alt_db=0.0,
        track_cap_db=0.0,
    ),
    # A batch without tracking, and one tracking with a price on a lone bed.
    "notrack": RobustParams(track_switch_db=0.0),
    "keep": RobustParams(
        track_keep_db=6.0,
        track_jump_db_per_m=30.0,
        bed_support_pings=1,
        bed_support_window=8.0,
        bed_support_rel=4.0,
    ),
    # A tail of no samples (every weaker candidate passes it), starting one past the
    # maximum, and a tighter support window.
    "tail0": RobustParams(bed_tail_len=0, bed_tail_start=1, bed_support_window=3.0),
    # The scanning head's own target (SCANNING_HEAD_PARAMS), and a stricter one.
    "scanning": RobustParams(first_level=90.0),
    "scanning2": RobustParams(first_level=40.0, snr_full=10.0, er_window=10.0, min_sigma=2.0),
}


def fmt(v: float) -> str:
    """A float Rust's ``parse`` reads back to the same bits."""
    return repr(float(v))


def opt(v: float | None) -> str:
    return "-" if v is None else fmt(v)


def params_line(name: str, p: RobustParams) -> str:
    fields = []
    for f in dataclasses.fields(p):
        v = getattr(p, f.name)
        if v is None:
            s = "none"
        elif isinstance(v, bool):
            raise TypeError(f.name)
        elif isinstance(v, int):
            s = str(v)
        else:
            s = fmt(v)
        fields.append(f"{f.name}={s}")
    return f"params {name} " + " ".join(fields)


class Writer:
    """Collects the echoes (each stored once) and the records."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.echoes: dict[bytes, str] = {}
        self.arrays: dict[str, np.ndarray] = {}

    def echo(self, x: np.ndarray, name: str) -> str:
        """The id of echo ``x`` (u8 when it is bytes, else f64), written on first use."""
        is_u8 = x.dtype == np.uint8
        key = (b"u8" if is_u8 else b"f64") + np.ascontiguousarray(x).tobytes()
        if key in self.echoes:
            return self.echoes[key]
        eid = f"{name}"
        assert eid not in self.arrays, eid
        self.echoes[key] = eid
        self.arrays[eid] = x
        if is_u8:
            self.lines.append(f"echo {eid} u8 {len(x)} {x.tobytes().hex()}")
        else:
            vals = " ".join(fmt(v) for v in x)
            self.lines.append(f"echo {eid} f64 {len(x)} {vals}")
        for ms in (1.0, 0.25):
            q25, s, sl = noise_floor(x.astype(np.float64), ms)
            self.lines.append(f"noise {eid} {fmt(ms)} {fmt(q25)} {fmt(s)} {fmt(sl)}")
        return eid

    def ping(
        self,
        eid: str,
        pname: str,
        gain: float | None = None,
        expected: float | None = None,
    ) -> None:
        x = self.arrays[eid]
        p = PARAMS[pname]
        if expected is not None:
            p = dataclasses.replace(p, expected=expected)
        r = robust_process(x.astype(np.float64), p, gain)
        cands = " ".join(
            f"{e} {fmt(c)} {fmt(conf)} {int(need)}" for e, c, conf, need in r.candidates
        )
        maxima = " ".join(str(int(m)) for m in r.maxima)
        self.lines.append(
            " ".join(
                [
                    "ping",
                    eid,
                    pname,
                    opt(gain),
                    opt(expected),
                    str(r.index),
                    str(r.peak),
                    fmt(r.confidence),
                    fmt(r.floor),
                    fmt(r.sigma),
                    str(r.blank),
                    str(r.rejected),
                    str(REASONS[r.reason]),
                    str(int(r.needs_support)),
                    "maxima",
                    str(len(r.maxima)),
                    *([maxima] if maxima else []),
                    "cands",
                    str(len(r.candidates)),
                    *([cands] if cands else []),
                ]
            )
        )

    def gain(self, eid: str, gain_db: float, pname: str) -> None:
        p = PARAMS[pname]
        y = normalize_gain(self.arrays[eid], gain_db, p)
        vals = " ".join(fmt(v) for v in y)
        self.lines.append(
            f"gain {eid} {fmt(gain_db)} {fmt(p.ref_gain_db)} {fmt(p.full_scale)} {vals}"
        )

    def batch(
        self,
        name: str,
        eids: list[str],
        pname: str,
        range_m: float,
        gains: np.ndarray | None = None,
        expected: np.ndarray | None = None,
        lag: int | None = None,
    ) -> None:
        p = PARAMS[pname]
        echoes = np.array([self.arrays[e] for e in eids]).astype(np.float64)
        n = echoes.shape[1]
        rows = robust_batch(echoes, range_m / n, p, expected, gains, lag)
        index = [r.index for r in rows]
        conf = [r.confidence for r in rows]
        offsets = np.concatenate([[0], np.cumsum([len(r.maxima) for r in rows])])
        med, c, support = robust_estimate(np.array(index), np.array(conf), p.cluster_level)
        out = [
            f"batch {name} {pname} {fmt(range_m)} {'-' if lag is None else lag} {len(eids)}",
            "rows " + " ".join(eids),
            "gains " + ("-" if gains is None else " ".join(fmt(g) for g in gains)),
            "expected " + ("-" if expected is None else " ".join(fmt(e) for e in expected)),
            "index " + " ".join(str(i) for i in index),
            "confidence " + " ".join(fmt(v) for v in conf),
            "rejected " + " ".join(str(r.rejected) for r in rows),
            "reason " + " ".join(str(REASONS[r.reason]) for r in rows),
            "offsets " + " ".join(str(int(o)) for o in offsets),
            "maxima " + " ".join(str(int(m)) for r in rows for m in r.maxima),
            f"estimate {fmt(p.cluster_level)} {fmt(med)} {fmt(c)} {support}",
            "end",
        ]
        self.lines.extend(ln.rstrip() for ln in out)


def regained(x: np.ndarray, db: float) -> np.ndarray:
    """``x`` as the head would have digitised it ``db`` dB higher: scaled, rounded,
    clipped to 0..127 (a sample the head clipped stays clipped going up)."""
    y = np.rint(x.astype(np.float64) * 10.0 ** (db / 20.0))
    y = np.where(x >= 127, np.maximum(y, 127.0), y)
    return np.clip(y, 0, 127).astype(np.uint8)


def real_pings(w: Writer) -> None:
    for tag, path, params in (
        ("cidco", ECHOSOUNDER, ("default", "alt1", "alt3", "tail0")),
        ("hanse", SCANNING, ("default", "alt1", "alt2", "scanning", "scanning2")),
    ):
        rec = read_852(path)
        per_m = rec.n_samples / float(rec.range_m[0])
        picks = np.linspace(0, len(rec) - 1, REAL_PINGS).astype(int)
        for i in picks:
            x = rec.echoes[i]
            g = float(rec.start_gain_db[i])
            dev = rec.profile_range_m[i]
            eid = w.echo(x, f"{tag}{i}")
            for pname in params:
                w.ping(eid, pname)
                w.ping(eid, pname, gain=g)
                if not math.isnan(dev):
                    w.ping(eid, pname, expected=float(dev) * per_m)
            for db in REGAIN_DB:
                rid = w.echo(regained(x, db), f"{tag}{i}g{int(db):+d}")
                for pname in params:
                    w.ping(rid, pname, gain=g + db)
        if tag == "cidco":
            w.gain(f"{tag}{picks[3]}", 2.0, "default")
            w.gain(f"{tag}{picks[3]}", 22.0, "default")
            w.gain(f"{tag}{picks[3]}", 10.0, "alt1")
        # Consecutive pings: the tracking and the support rule see neighbours.
        start = 300 if tag == "cidco" else 600
        rows = range(start, start + 30)
        eids = [w.echo(rec.echoes[i], f"{tag}{i}") for i in rows]
        gains = rec.start_gain_db[list(rows)].astype(np.float64)
        rng = float(rec.range_m[0])
        w.batch(f"{tag}-default", eids, "default", rng)
        w.batch(f"{tag}-gain", eids, "default", rng, gains=gains)
        w.batch(f"{tag}-keep", eids, "keep", rng, gains=gains)
        w.batch(f"{tag}-alt1", eids, "alt1", rng, gains=gains)
        w.batch(f"{tag}-alt2-lag", eids, "alt2", rng, lag=2)
        w.batch(f"{tag}-notrack", eids, "notrack", rng)
        w.batch(f"{tag}-tail0", eids, "tail0", rng, gains=gains)
        dev = rec.profile_range_m[list(rows)] * per_m
        dev[::3] = np.nan
        w.batch(f"{tag}-expected", eids, "default", rng, expected=dev)
        if tag == "hanse":
            w.batch(f"{tag}-scanning", eids, "scanning", rng, gains=gains)


def sim_pings(w: Writer) -> None:
    from nimscore.sim import EchoSynth, Pose, World

    lake = EchoSynth(World.lake(seed=5), seed=5, bubble_prob=0.4)
    xs = np.linspace(5.0, 60.0, 16)
    eids = []
    for k, x in enumerate(xs):
        s = lake.ping(Pose(float(x), 0.0, 0.3), train_deg=0, range_m=10.0, sway_deg=2.0)
        eid = w.echo(s.echo, f"lake{k}")
        eids.append(eid)
        for pname in ("default", "alt1", "alt3"):
            w.ping(eid, pname)
        w.ping(eid, "default", gain=18.0)
    w.batch("lake-default", eids, "default", 10.0)
    w.batch("lake-keep", eids, "keep", 10.0, lag=1)
    tank = EchoSynth(World.mesocosm("rock", depth_m=3.0, width_m=3.6), seed=3)
    teids = []
    for k in range(8):
        s = tank.ping(Pose(0, 0, 0.1), train_deg=0, range_m=10.0, gain_db=16)
        eid = w.echo(s.echo, f"tank{k}")
        teids.append(eid)
        for pname in ("default", "alt1", "alt2"):
            w.ping(eid, pname)
        w.ping(eid, "default", gain=16.0)
    w.batch("tank-gain", teids, "default", 10.0, gains=np.full(len(teids), 16.0))


def bumps(n: int, floor: float, *peaks: tuple[float, float, float]) -> np.ndarray:
    x = np.full(n, floor, dtype=np.float64)
    i = np.arange(n)
    for c, h, wd in peaks:
        x += h * np.exp(-0.5 * ((i - c) / wd) ** 2)
    return np.round(x, 4)


def edge_pings(w: Writer) -> None:
    cases: dict[str, np.ndarray] = {}
    cases["one5"] = np.array([5], np.uint8)
    cases["one127"] = np.array([127], np.uint8)
    cases["two"] = np.array([0, 100], np.uint8)
    cases["two_down"] = np.array([100, 0], np.uint8)
    cases["three"] = np.array([3, 1, 2], np.uint8)
    cases["three_peak"] = np.array([0, 90, 0], np.uint8)
    cases["flat0"] = np.zeros(500, np.uint8)
    cases["flat40"] = np.full(500, 40, np.uint8)
    cases["flat127"] = np.full(500, 127, np.uint8)
    cases["flat_f"] = np.full(64, 12.5)
    ring = np.clip(np.rint(bumps(500, 3.0, (0, 124, 12))), 0, 127).astype(np.uint8)
    # a saturated ring-down, a bed plateau at full scale and its multiple
    x = ring.copy()
    x[:25] = 127
    x[200:216] = 127
    x[216:260] = np.linspace(90, 10, 44).astype(np.uint8)
    x[400:410] = 60
    cases["sat_plateau"] = x
    # the bed at the last sample (the open end is a maximum)
    x = ring.copy()
    x[490:] = np.linspace(20, 110, 10).astype(np.uint8)
    cases["bed_last"] = x
    x = ring.copy()
    x[-1] = 120
    cases["spike_last"] = x
    x = ring.copy()
    x[495:] = 127
    cases["plateau_last"] = x
    # a bed right after the ring-down and one in it
    cases["bed_after_ring"] = np.clip(np.rint(bumps(500, 3.0, (0, 60, 8), (40, 110, 3))), 0, 255)
    cases["bed_in_ring"] = np.clip(np.rint(bumps(500, 3.0, (0, 60, 14), (15, 110, 3))), 0, 255)
    # multiples at 2x and 3x, each weaker; one strong "multiple" that is no multiple
    cases["multiples"] = bumps(500, 5.0, (0, 40, 6), (100, 100, 3), (200, 50, 3), (300, 34, 3))
    cases["multiples_boundary"] = bumps(
        500, 5.0, (0, 40, 6), (100, 60, 3), (206, 120, 3), (303, 40, 3), (406, 20, 3)
    )
    # two equal echoes (first_rel tie, the rival as strong as the bed)
    cases["twins"] = bumps(500, 8.0, (0, 30, 5), (150, 80, 4), (250, 80, 4))
    # a sharp fish ahead of a bed with a tail
    x = bumps(500, 6.0, (0, 30, 5), (120, 90, 1.5), (300, 100, 3))
    x[305:360] += 40.0 * np.exp(-np.arange(55) / 15.0)
    cases["fish_bed"] = x
    # an echo weaker than the ring-down (weak), clutter with a tail ahead of a bed
    cases["weak"] = bumps(500, 4.0, (0, 80, 10), (250, 60, 4))
    x = bumps(500, 4.0, (0, 60, 10), (80, 70, 3), (300, 110, 4))
    x[84:110] += 12.0
    cases["clutter"] = x
    # floats: non-integers, negatives, a sawtooth
    cases["floats"] = bumps(300, -2.25, (0, 50.5, 7), (180, 77.3, 3.3))
    cases["saw"] = np.tile(np.array([0, 127], np.uint8), 150)
    cases["ramp"] = np.linspace(0, 127, 400).astype(np.uint8)
    # the head's target: a run at the level, equal maxima, a run to the end
    x = np.full(252, 5, np.uint8)
    x[10] = 89
    x[40:44] = [90, 120, 120, 80]
    x[60] = 127
    x[248:] = [95, 96, 96, 97]
    cases["target"] = x
    x = np.full(252, 5, np.uint8)
    x[-1] = 90
    cases["target_last"] = x
    # a median that is echo: the lower tail gives the spread
    x = np.full(500, 100, np.uint8)
    x[:100] = np.arange(100) % 7
    x[300:320] = 127
    cases["median_echo"] = x
    for name, x in cases.items():
        if x.dtype != np.uint8 and np.all(x == np.rint(x)) and x.min() >= 0 and x.max() <= 255:
            x = x.astype(np.uint8)
        eid = w.echo(x, name)
        for pname in PARAMS:
            w.ping(eid, pname)
        w.ping(eid, "default", gain=0.0)
        w.ping(eid, "default", gain=30.0)
        w.ping(eid, "alt1", gain=4.0)
        n = len(x)
        for e in (n * 0.4, 0.0, n + 30.0):
            w.ping(eid, "default", expected=e)
            w.ping(eid, "scanning2", expected=e)
    for name in ("two", "sat_plateau", "floats", "flat127"):
        for g in (0.0, 12.0, 18.5):
            w.gain(name, g, "default")
        w.gain(name, 30.0, "alt1")


def random_pings(w: Writer) -> None:
    rng = np.random.default_rng(20240611)
    for k in range(40):
        n = int(rng.integers(40, 520))
        floor = float(rng.uniform(0, 20))
        noise = rng.uniform(0.5, 6.0)
        x = floor + noise * rng.standard_normal(n)
        ring_h, ring_w = rng.uniform(0, 130), rng.uniform(2, 20)
        x += ring_h * np.exp(-0.5 * (np.arange(n) / ring_w) ** 2)
        for _ in range(int(rng.integers(0, 5))):
            c, h, wd = rng.uniform(0, n), rng.uniform(5, 140), rng.uniform(0.7, 6)
            x += h * np.exp(-0.5 * ((np.arange(n) - c) / wd) ** 2)
            if rng.random() < 0.5:
                tail = np.arange(n) - c
                x += np.where(tail > 0, 0.3 * h * np.exp(-tail / rng.uniform(3, 30)), 0.0)
        if k % 3 == 2:
            x = np.round(x, 2)  # a float echo
        else:
            x = np.clip(np.rint(x), 0, 127).astype(np.uint8)
        eid = w.echo(x, f"rand{k}")
        for pname in ("default", "alt1", "alt2", "alt3", "notrack", "tail0", "scanning2"):
            w.ping(eid, pname)
        w.ping(eid, "default", gain=float(rng.uniform(-5, 30)))
        w.ping(eid, "alt1", expected=float(rng.uniform(0, n)))
    # batches of random pings of one length
    for b, pname in enumerate(("default", "keep", "alt1", "alt2")):
        n = 200
        base = 20.0 + 30.0 * np.sin(np.arange(12) / 3.0) + 100.0
        eids = []
        for r in range(12):
            x = 6.0 + 2.0 * rng.standard_normal(n)
            x += 70.0 * np.exp(-0.5 * (np.arange(n) / 5.0) ** 2)
            c = base[r] * rng.uniform(0.97, 1.03)
            x += rng.uniform(30, 130) * np.exp(-0.5 * ((np.arange(n) - c) / 2.5) ** 2)
            if rng.random() < 0.4:
                x += rng.uniform(40, 120) * np.exp(
                    -0.5 * ((np.arange(n) - rng.uniform(20, 190)) / 1.5) ** 2
                )
            eids.append(w.echo(np.clip(np.rint(x), 0, 127).astype(np.uint8), f"rb{b}r{r}"))
        gains = rng.uniform(4, 20, 12) if b % 2 else None
        lag = None if b < 2 else b - 2
        w.batch(f"rand-{pname}", eids, pname, 7.5, gains=gains, lag=lag)


def small_vectors(w: Writer) -> None:
    rng = np.random.default_rng(7)
    for _ in range(150):
        n = int(rng.integers(1, 12))
        low = int(rng.choice([0, 90]))  # beds at sample 0 too
        index = np.where(rng.random(n) < 0.25, -1, rng.integers(low, low + 41, n))
        needs = rng.random(n) < 0.6
        pings = int(rng.integers(0, 5))
        window = float(rng.choice([0.0, 5.0, 10.0, 20.0, 7.5]))
        out = isolated(index, needs, pings, window)
        w.lines.append(
            f"isolated {pings} {fmt(window)} {n} "
            + " ".join(str(int(i)) for i in index)
            + " "
            + " ".join(str(int(v)) for v in needs)
            + " "
            + " ".join(str(int(v)) for v in out)
        )
    for bed, strength, cap in [
        (50.0, 50.0, 12.0),
        (50.0, 100.0, 12.0),
        (50.0, 5000.0, 12.0),
        (50.0, 0.5, 12.0),
        (0.0, 10.0, 12.0),
        (-1.0, 10.0, 12.0),
        (50.0, 0.0, 12.0),
        (0.0, 0.0, 12.0),
        (0.0, -1.0, 12.0),
        (50.0, -3.0, 12.0),
        (1e-300, 1e-300, 3.0),
        (30.0, 47.5, 0.0),
        (30.0, 47.5, 6.0),
        (30.0, 11.0, 6.0),
        (30.0, 11.0, 9.0),
        (math.inf, 10.0, 12.0),
    ]:
        out = shortfall_db(bed, strength, cap)
        w.lines.append(f"shortfall {fmt(bed)} {fmt(strength)} {fmt(cap)} {fmt(out)}")


def track_vectors(w: Writer) -> None:
    """``track_batch`` on rows built directly (a bed drifting across the rows, clutter,
    rows with an expected range), so that the path's costs decide."""
    rng = np.random.default_rng(5)
    settings = [
        ("default", 0.02),
        ("keep", 0.02),
        ("alt1", 0.1),
        ("alt2", 0.5),
        ("default", 0.0596),
    ]
    for case in range(240):
        pname, res = settings[case % len(settings)]
        p = PARAMS[pname]
        n = int(rng.integers(2, 9))
        # edges are samples (>= 0); a row's own index is one of them or -1
        bed = np.abs(rng.uniform(20, 200) + rng.uniform(-8, 8) * np.arange(n))
        rows, fixed, toks = [], [], []
        for i in range(n):
            edges: list[int] = []
            if rng.random() < 0.8:
                edges.append(round(float(bed[i])))
            for _ in range(int(rng.integers(0, 3))):
                e = int(rng.integers(0, 260))
                if e not in edges:
                    edges.append(e)
            edges.sort()
            costs = [float(np.round(rng.uniform(-14, 14), 3)) for _ in edges]
            fix = bool(rng.random() < 0.2)
            if fix:
                index = int(rng.choice([-1, 0, round(float(bed[i]))]))
            elif costs and rng.random() < 0.85:
                index = edges[int(np.argmin(costs))]
            else:
                index = -1
            cands = tuple((e, c, 0.5, False) for e, c in zip(edges, costs, strict=True))
            rows.append(RobustPing(index, index, 0.5, np.zeros(0, np.int64), 0.0, 1.0, 0,
                                   candidates=cands))  # fmt: skip
            fixed.append(fix)
            toks += [str(index), str(int(fix)), str(len(edges))]
            toks += [f"{e} {fmt(c)}" for e, c in zip(edges, costs, strict=True)]
        lag = [None, 0, 1, 3][case % 4]
        out = track_batch(rows, np.array(fixed), res, p, lag)
        w.lines.append(
            f"track {pname} {fmt(res)} {'-' if lag is None else lag} {n} "
            + " ".join(toks)
            + " out "
            + " ".join(str(r.index) for r in out)
        )


def cluster_lines() -> list[str]:
    rng = np.random.default_rng(11)
    lines = []
    fixed = [
        ([0.0, 5.0, 11.0, 10.9], 5.0),
        ([3.0, 1.0, 2.0], 0.5),
        ([], 1.0),
        ([4.0], 0.0),
        ([2.0, 2.0, 2.0], 0.0),
        ([1.0, 3.0, 1.0, 3.0], 2.0),
        ([1.0, 3.0, 1.0, 3.0], 1.999),
        ([-5.0, -0.0, 0.0, 5.0], 5.0),
        ([1e9, -1e9, 0.0], 1e9),
    ]
    for v, level in fixed:
        lines.append(cluster_line(np.array(v, np.float64), level))
    for _ in range(120):
        n = int(rng.integers(1, 30))
        if rng.random() < 0.5:
            v = rng.integers(0, 60, n).astype(np.float64)  # ties and gaps at the level
            level = float(rng.integers(0, 8))
        else:
            v = np.round(rng.uniform(-50, 50, n), 1)
            level = float(np.round(rng.uniform(0, 10), 1))
        lines.append(cluster_line(v, level))
    fixed_est = [
        ([-1, 100, 102, 101, 300, 301, -1, 104], [0.9, 0.5, 0.5, 0.5, 0.8, 0.8, 0.9, 0.2], 5.0),
        ([100, 300, 301, 305, -1], [0.5, 0.25, 0.25, 0.25, 0.0], 5.0),
        ([300, 100, 301, 102], [0.25, 0.5, 0.75, 0.5], 5.0),
        ([-1, -1], [1.0, 1.0], 5.0),
        ([], [], 5.0),
        ([7], [0.0], 0.0),
        ([10, 10, 20, 20], [0.5, 0.5, 0.5, 0.5], 0.0),
        ([10, 20, 30], [1.0, 1.0, 1.0], 10.0),
        ([10, 20, 30, 40], [1.0, 1.0, 1.0, 1.0], 10.0),
        ([5, 6], [2.0, 3.0], 1.0),
        ([5, 9], [-1.0, -2.0], 1.0),
        ([0, -1, 0, 3], [0.5, 0.9, 0.25, 0.5], 2.0),
        ([0, 40], [0.5, 0.5], 5.0),
        ([40, 0], [0.5, 0.5], 5.0),
        ([1, 2, 3, 20, 21, 22], [0.25, 0.25, 0.25, 0.25, 0.25, 0.25], 1.0),
        ([1, 2, 20, 21, 22], [0.5, 0.5, 0.25, 0.25, 0.5], 1.0),
    ]
    for idx, conf, level in fixed_est:
        lines.append(estimate_line(np.array(idx, np.int64), np.array(conf, np.float64), level))
    for _ in range(120):
        n = int(rng.integers(1, 25))
        idx = np.where(rng.random(n) < 0.2, -1, rng.integers(0, 80, n))
        conf = np.round(rng.choice([0.25, 0.5, 1.0], n) if rng.random() < 0.4 else rng.random(n), 3)
        level = float(rng.choice([0.0, 1.0, 2.5, 5.0, 12.0]))
        lines.append(estimate_line(idx, conf, level))
    return lines


def cluster_line(v: np.ndarray, level: float) -> str:
    labels = cluster_1d(v, level)
    toks = [fmt(level), str(len(v)), *(fmt(x) for x in v), *(str(int(x)) for x in labels)]
    return "cluster " + " ".join(toks)


def estimate_line(idx: np.ndarray, conf: np.ndarray, level: float) -> str:
    if len(idx) == 0:
        med, c, support = math.nan, 0.0, 0
    else:
        med, c, support = robust_estimate(idx, conf, level)
    toks = [fmt(level), str(len(idx)), *(str(int(i)) for i in idx), *(fmt(x) for x in conf)]
    return "estimate " + " ".join([*toks, fmt(med), fmt(c), str(support)])


HEADER = """\
# Generated by tools/make_rust_spec_vectors.py from the NumPy reference
# (nimscore.reference), not from Rust. Do not edit: regenerate with
#   PYTHONPATH=python python tools/make_rust_spec_vectors.py
# The format is described at the top of that script.
"""


def main() -> None:
    w = Writer()
    for name, p in PARAMS.items():
        w.lines.append(params_line(name, p))
    edge_pings(w)
    real_pings(w)
    sim_pings(w)
    random_pings(w)
    small_vectors(w)
    track_vectors(w)
    OUT.mkdir(parents=True, exist_ok=True)
    robust = OUT / "robust_vectors.txt"
    robust.write_text(HEADER + "\n".join(w.lines) + "\n", encoding="utf-8")
    cluster = OUT / "cluster_vectors.txt"
    cluster.write_text(HEADER + "\n".join(cluster_lines()) + "\n", encoding="utf-8")
    for f in (robust, cluster):
        sys.stdout.write(f"{f.relative_to(ROOT)}: {f.stat().st_size} bytes\n")


if __name__ == "__main__":
    main()
