"""A small sediment classifier on echo line-shape features (seed §6.2).

Each scene (a set of pings of one patch of bed) is summarised by the median,
over its pings, of five features computed in windows expressed in METRES
(not samples), with energies integrated over metres (``sum(echo**2) * h``),
so that the range setting and the number of samples per ping (the sample
spacing ``h``) drop out. With ``b`` the bed's leading edge (the echo core's),
``p`` the highest sample within 0.15 m after it, ``D = b h`` the bed range:

``far_tail``
    energy in ``[p + 0.4 m, p + 0.4 m + D / 4)`` over the first echo's energy
    ``first`` = ``[b - 0.05 m, p + 0.4 m)``: the long (side-lobe, sub-bottom)
    tail, a ratio so gain- and level-free (mud, rock: high; clay: low);
``log10 width``
    ``first / peak**2`` (m): the equivalent thickness of the bottom line;
``log10 hardness``
    second echo (``[b + P - 0.1 m, b + P + 0.4 m)``, ``P`` the multiple period
    of :func:`~nimscore.semantic.features.echo_features`) over ``first``: a
    ratio of two echoes of the same ping, so free of gain and of the TVG;
``log10 contrast``
    how clean and regular the multiples are (``comb_contrast``);
``log10 first``
    the first-echo energy (counts^2 m; gain-dependent: trained over 8..16 dB).

The features still drift with depth (beam footprint, spreading of the
scattered share on each bounce, the slope of the bed in a lake), so the model
is a Gaussian naive Bayes whose class means are LINEAR in ``log10 D``, with
two components per class -- one fitted on tanks (flat beds), one on lake
positions (sloping, undulating beds) -- and equal priors over classes; the
posterior of a class is the sum of its components'. A feature that is NaN
for the scene (e.g. no room for the multiples) is left out of the
likelihood. The label is ``"unknown"`` when the top class posterior is below
:data:`MIN_CONFIDENCE`, when fewer than half the pings have a bottom, or when
the scene lies outside the training range: a feature outside the training
``[min, max]`` widened by :data:`RANGE_MARGIN` pooled standard deviations,
or more than :data:`MAX_Z` standard deviations from the best component of
the winning class.

The constants below were produced by :func:`train_default` (
:func:`fit_classifier` on :func:`simulate_scenes`): 40 mesocosm scenes a
class (seed 1; tanks 0.5..6 m deep, log-uniform, the head 0.05..0.3 m under
the surface) and 10 lake scenes a class on each of ``World.lake(10..14)``;
every scene: gain 8..16 dB, sway 0..2 deg, 12 pings, 252 or 500 samples,
one of the two shortest 852 ranges of at least 3.5 x the depth.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .features import echo_features

__all__ = [
    "CLASSES",
    "SCENE_FEATURES",
    "SedimentResult",
    "classify_sediment",
    "fit_classifier",
    "scene_features",
    "simulate_scenes",
    "train_default",
]

log = logging.getLogger(__name__)

#: Class labels, in the order of the posterior.
CLASSES: tuple[str, ...] = ("sand", "clay", "mud", "rock")
#: Environments: one mixture component per class and environment.
ENVIRONMENTS: tuple[str, ...] = ("mesocosm", "lake")
#: Scene features, in the order of the parameter tables.
SCENE_FEATURES: tuple[str, ...] = ("far_tail", "width", "hardness", "contrast", "first")
#: Below this posterior the label is "unknown".
MIN_CONFIDENCE = 0.6
#: Widening (in pooled component standard deviations) of the training range.
RANGE_MARGIN = 3.0
#: Largest distance (standard deviations) from the winning class' best component, per feature.
MAX_Z = 6.0
#: Lake zones (x ranges, m) of each sediment in ``World.lake``, 1 m inside the patch edges.
LAKE_ZONES: dict[str, tuple[tuple[float, float], ...]] = {
    "sand": ((1.0, 13.0), (69.0, 70.0)),
    "clay": ((21.0, 27.0),),
    "mud": ((15.0, 19.0), (29.0, 56.0)),
    "rock": ((58.0, 67.0),),
}
#: The 852 range settings (m) the scenes are drawn with.
RANGES_M: tuple[float, ...] = (5.0, 10.0, 20.0, 30.0)

# --- fitted parameters (train_default(), see module docstring) ---
#: Components: class x environment, class-major (sand/mesocosm, sand/lake, clay/...).
INTERCEPT = np.array(
    [
        [0.064, -0.7855, -0.756, 1.5375, 3.3207],
        [0.0425, -0.9719, -1.9227, 0.5471, 3.0928],
        [0.0079, -1.0112, -0.5286, 2.6761, 3.1744],
        [0.1462, 3.8053, -4.23, -5.6692, 1.8948],
        [0.1453, -0.8084, -1.186, 0.3814, 3.2371],
        [0.0296, -0.8881, -1.5798, -1.5365, 2.321],
        [0.2484, -0.579, -0.0949, 1.0866, 3.6285],
        [-0.2983, -0.7221, -2.4121, 0.1396, 3.483],
    ]
)
SLOPE = np.array(
    [
        [0.5162, 0.2538, 0.0992, 0.1347, 0.3271],
        [0.4744, 0.6722, -0.4399, 0.0586, 0.7997],
        [0.0887, 0.2292, 0.2216, 0.0595, 0.2103],
        [-0.1025, -6.6831, 3.4383, 10.6325, 2.0031],
        [0.2201, 0.2179, -1.1137, 1.6144, 0.0252],
        [0.3371, 0.2938, -0.2709, 4.5565, 1.2147],
        [1.4411, 0.1441, -0.0258, 0.4979, 0.1432],
        [2.047, 0.4544, 2.4921, 1.3542, 0.4322],
    ]
)
STDS = np.array(
    [
        [0.1477, 0.1286, 0.3884, 0.4083, 0.2888],
        [0.0777, 0.0993, 0.3145, 0.3698, 0.2124],
        [0.02, 0.1351, 0.3085, 0.6021, 0.1392],
        [0.0292, 0.2534, 0.3223, 0.5269, 0.1402],
        [0.0724, 0.1285, 0.2768, 0.3485, 0.1972],
        [0.1008, 0.121, 0.3156, 0.4689, 0.2179],
        [0.3721, 0.0555, 0.1127, 0.3719, 0.0557],
        [0.232, 0.0691, 0.336, 0.2192, 0.0809],
    ]
)
FEATURE_MIN = np.array([0.0004, -1.2972, -3.3952, -0.7967, 2.0866])
FEATURE_MAX = np.array([2.3683, 0.0728, 0.0616, 3.3024, 3.8062])
LOG_DEPTH_RANGE = np.array([-0.5376, 0.7694])
# --- end of fitted parameters ---
_PARAMS = {"INTERCEPT": INTERCEPT, "SLOPE": SLOPE, "STDS": STDS}


@dataclass(frozen=True)
class SedimentResult:
    """Outcome of :func:`classify_sediment`.

    Attributes
    ----------
    label : str
        ``"sand"``, ``"clay"``, ``"mud"``, ``"rock"`` or ``"unknown"``.
    confidence : float
        Posterior probability of the most likely class (0 when no features).
    features : dict of str to float
        The scene features (:data:`SCENE_FEATURES`) and the share of pings
        with a bottom (``"bottom_share"``).
    posterior : dict of str to float
        Posterior of every class.
    """

    label: str
    confidence: float
    features: dict[str, float]
    posterior: dict[str, float]


def _ping_features(pings_2d: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-ping feature matrix (n_pings, 5) in the order of :data:`SCENE_FEATURES`, and bed range.

    Windows are in metres and energies integrated over metres (module docstring).
    """
    f = echo_features(pings_2d, range_m)
    a = np.asarray(pings_2d)
    n_p, n_s = a.shape
    h = float(range_m) / n_s
    b = f["bottom_index"]
    ok = np.isfinite(b)
    bi = np.where(ok, b, 0).astype(np.int64)
    sq = a.astype(np.float64) ** 2
    cum = np.zeros((n_p, n_s + 1))
    np.cumsum(sq, axis=1, out=cum[:, 1:])
    rows = np.arange(n_p)

    def n_of(metres: float) -> int:
        return max(1, round(metres / h))

    def energy(start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        lo = np.clip(start, 0, n_s)
        hi = np.clip(stop, 0, n_s)
        e = (cum[rows, hi] - cum[rows, lo]) * h
        return np.where(stop <= n_s, e, np.nan)

    k = n_of(0.15) + 1
    cols = np.clip(bi[:, None] + np.arange(k)[None, :], 0, n_s - 1)
    seg = np.take_along_axis(a, cols, axis=1).astype(np.float64)
    peak = seg.max(axis=1)
    p = bi + np.argmax(seg, axis=1)
    first = energy(bi - n_of(0.05), p + n_of(0.4))
    far = energy(p + n_of(0.4), p + n_of(0.4) + np.rint(0.25 * bi).astype(np.int64))
    period = f["period_m"] / h
    has2 = np.isfinite(period)
    pi = np.where(has2, np.rint(np.where(has2, period, 0.0)), 0).astype(np.int64)
    e2 = np.where(has2, energy(bi + pi - n_of(0.1), bi + pi + n_of(0.4)), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols_out = np.stack(
            [
                far / first,
                np.log10(first / np.maximum(peak, 1.0) ** 2),
                np.log10(e2 / first),
                np.log10(f["comb_contrast"]),
                np.log10(first),
            ],
            axis=1,
        )
    cols_out[~ok] = np.nan
    cols_out[~np.isfinite(cols_out)] = np.nan
    return cols_out, f["bottom_range_m"]


def scene_features(pings_2d: np.ndarray, range_m: float) -> tuple[np.ndarray, float, float]:
    """Scene feature vector (:data:`SCENE_FEATURES`), share of pings with a bottom, log10 depth.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Pings of one scene.
    range_m : float
        Range setting.

    Returns
    -------
    tuple of numpy.ndarray (5,), float and float
        Medians over pings (NaN where no ping has the feature), bottom share,
        ``log10`` of the median bed range (m; NaN without a bottom).
    """
    cols, bed = _ping_features(pings_2d, range_m)
    share = float(np.mean(np.isfinite(bed)))
    out = np.full(cols.shape[1], np.nan)
    for j in range(cols.shape[1]):  # loop over the 5 features, not the pings
        v = cols[:, j]
        if np.any(np.isfinite(v)):
            out[j] = float(np.nanmedian(v))
    good = bed[np.isfinite(bed) & (bed > 0)]
    log_depth = float(np.log10(np.median(good))) if len(good) else float("nan")
    return out, share, log_depth


def _component_loglik(
    x: np.ndarray, log_depth: float, params: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Log-likelihood of ``x`` under each component (NaN features left out)."""
    pr = _PARAMS if params is None else params
    use = np.isfinite(x)
    if not np.any(use) or not np.isfinite(log_depth):
        return np.full(len(pr["INTERCEPT"]), np.nan)
    mu = pr["INTERCEPT"] + pr["SLOPE"] * log_depth
    sd = pr["STDS"]
    z = (x[None, use] - mu[:, use]) / sd[:, use]
    return -0.5 * np.sum(z**2, axis=1) - np.sum(np.log(sd[:, use]), axis=1)


def _posterior(
    x: np.ndarray, log_depth: float, params: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Class posterior (:data:`CLASSES` order; NaN when no usable feature)."""
    ll = _component_loglik(x, log_depth, params)
    if not np.all(np.isfinite(ll)):
        return np.full(len(CLASSES), np.nan)
    ll = ll - ll.max()
    p = np.exp(ll).reshape(len(CLASSES), len(ENVIRONMENTS))  # equal priors
    pc = p.sum(axis=1)
    return pc / pc.sum()


def classify_sediment(pings_2d: np.ndarray, range_m: float) -> SedimentResult:
    """Classify the bed under a set of pings as sand, clay, mud, rock or unknown.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Downward pings of one patch of bed (a few to a few tens).
    range_m : float
        Range setting of the pings; it should leave room for the second echo
        (about 2.5 x the depth) or the multiple features are left out.

    Returns
    -------
    SedimentResult
        ``features`` also holds ``"bottom_share"`` and ``"log_depth"``.

    Raises
    ------
    InputError, InputTypeError
        As :func:`~nimscore.semantic.features.echo_features`.

    Examples
    --------
    >>> import numpy as np
    >>> classify_sediment(np.ones((8, 500), np.uint8), 5.0).label
    'unknown'
    """
    x, share, log_depth = scene_features(pings_2d, range_m)
    feats = dict(zip(SCENE_FEATURES, (float(v) for v in x), strict=True))
    feats["bottom_share"] = share
    feats["log_depth"] = log_depth
    post = _posterior(x, log_depth)
    if share < 0.5 or not np.all(np.isfinite(post)):
        return SedimentResult("unknown", 0.0, feats, dict.fromkeys(CLASSES, 0.0))
    k = int(np.argmax(post))
    conf = float(post[k])
    use = np.isfinite(x)
    pooled = np.sqrt(np.mean(STDS**2, axis=0))
    lo = FEATURE_MIN - RANGE_MARGIN * pooled
    hi = FEATURE_MAX + RANGE_MARGIN * pooled
    out_of_range = bool(np.any((x[use] < lo[use]) | (x[use] > hi[use])))
    out_of_range |= not (LOG_DEPTH_RANGE[0] - 0.2 <= log_depth <= LOG_DEPTH_RANGE[1] + 0.2)
    comps = np.arange(len(ENVIRONMENTS)) + k * len(ENVIRONMENTS)
    ll = _component_loglik(x, log_depth)
    c = int(comps[np.argmax(ll[comps])])
    mu = INTERCEPT[c] + SLOPE[c] * log_depth
    too_far = bool(np.any(np.abs((x[use] - mu[use]) / STDS[c, use]) > MAX_Z))
    label = CLASSES[k]
    if conf < MIN_CONFIDENCE or out_of_range or too_far:
        log.debug(
            "unknown: best %s p=%.2f out_of_range=%s too_far=%s", label, conf, out_of_range, too_far
        )
        label = "unknown"
    return SedimentResult(label, conf, feats, dict(zip(CLASSES, map(float, post), strict=True)))


def fit_classifier(
    x: np.ndarray,
    labels: Sequence[str],
    log_depth: np.ndarray,
    environments: Sequence[str],
    *,
    min_std: float = 0.02,
) -> dict[str, np.ndarray]:
    """Fit the depth-linear naive-Bayes mixture from scene features.

    Parameters
    ----------
    x : numpy.ndarray, shape (n_scenes, 5)
        Scene features (:func:`scene_features`); NaN entries are ignored.
    labels : sequence of str
        Class of each scene, each in :data:`CLASSES`.
    log_depth : numpy.ndarray, shape (n_scenes,)
        ``log10`` bed range of each scene (:func:`scene_features`).
    environments : sequence of str
        Environment of each scene, each in :data:`ENVIRONMENTS`.
    min_std : float
        Floor of every standard deviation.

    Returns
    -------
    dict
        ``INTERCEPT``, ``SLOPE`` and ``STDS`` (8 x 5: component = class x
        environment, class-major), ``FEATURE_MIN``, ``FEATURE_MAX`` (5,) and
        ``LOG_DEPTH_RANGE`` (2,): paste them into this module to update it.
    """
    x = np.asarray(x, dtype=np.float64)
    lab = np.asarray(labels)
    env = np.asarray(environments)
    d = np.asarray(log_depth, dtype=np.float64)
    n_f = len(SCENE_FEATURES)
    if x.ndim != 2 or x.shape[1] != n_f or not (len(lab) == len(env) == len(d) == len(x)):
        raise InputError("x", f"must be (n_scenes, {n_f}) with one label, depth, environment each")
    bad = (set(lab.tolist()) - set(CLASSES)) | (set(env.tolist()) - set(ENVIRONMENTS))
    if bad:
        raise InputError("labels", f"unknown classes or environments {sorted(bad)}")
    n_c = len(CLASSES) * len(ENVIRONMENTS)
    icpt, slope, stds = np.zeros((n_c, n_f)), np.zeros((n_c, n_f)), np.ones((n_c, n_f))
    for i, c in enumerate(CLASSES):
        for j, e in enumerate(ENVIRONMENTS):
            row = i * len(ENVIRONMENTS) + j
            m = (lab == c) & (env == e) & np.isfinite(d)
            for f in range(n_f):
                v = m & np.isfinite(x[:, f])
                if np.sum(v) < 4:
                    raise InputError("labels", f"need >= 4 scenes of {c!r} in {e!r}")
                a = np.stack([np.ones(np.sum(v)), d[v]], axis=1)
                beta = np.linalg.lstsq(a, x[v, f], rcond=None)[0]
                res = x[v, f] - a @ beta
                icpt[row, f], slope[row, f] = beta
                stds[row, f] = max(float(np.sqrt(np.mean(res**2))), min_std)
    return {
        "INTERCEPT": icpt,
        "SLOPE": slope,
        "STDS": stds,
        "FEATURE_MIN": np.nanmin(x, axis=0),
        "FEATURE_MAX": np.nanmax(x, axis=0),
        "LOG_DEPTH_RANGE": np.array([np.nanmin(d), np.nanmax(d)]),
    }


def simulate_scenes(
    kind: str = "mesocosm",
    *,
    n_per_class: int = 20,
    n_pings: int = 12,
    seed: int = 0,
    depths: tuple[float, float] = (0.5, 6.0),
    gains: tuple[float, float] = (8.0, 16.0),
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Scene features, labels and log10 depths of simulated scenes (training and validation).

    Parameters
    ----------
    kind : {"mesocosm", "lake"}
        ``"mesocosm"``: one-sediment tanks ``depths`` deep (log-uniform),
        ``max(1, 1.2 x depth)`` m wide, the head 0.05..0.3 m deep.
        ``"lake"``: :meth:`World.lake(seed) <nimscore.sim.World.lake>` at
        positions 1 m inside each sediment's patch (:data:`LAKE_ZONES`),
        across ``y = -1..1`` m, the head 0.2 m deep; the truth is checked with
        ``world.sediment``. Every scene: range one of the two shortest
        :data:`RANGES_M` of at least 3.5 x the depth, 252 or 500 samples.
    n_per_class, n_pings : int
        Scenes per class and pings per scene.
    seed : int
        Seeds the scene draws, the lake and the synthesiser.
    depths, gains : tuple of float
        Ranges of tank depth (m, mesocosm only) and start gain (dB).

    Returns
    -------
    tuple of numpy.ndarray (n_scenes, 5), list of str and numpy.ndarray (n_scenes,)
    """
    from ..sim import EchoSynth, Pose, World

    if kind not in ENVIRONMENTS:
        raise InputError("kind", f"must be one of {ENVIRONMENTS}, got {kind!r}")
    rng = np.random.default_rng(seed)
    xs, labels, ds = [], [], []
    lake = World.lake(seed) if kind == "lake" else None
    for c in CLASSES:
        for _ in range(n_per_class):
            gain = float(rng.uniform(*gains))
            sway = float(rng.uniform(0.0, 2.0))
            n_s = int(rng.choice([252, 500]))
            if lake is None:
                depth = float(np.exp(rng.uniform(np.log(depths[0]), np.log(depths[1]))))
                world = World.mesocosm(c, depth_m=depth, width_m=max(1.0, 1.2 * depth))
                pose = Pose(
                    float(rng.uniform(-0.1, 0.1)),
                    float(rng.uniform(-0.1, 0.1)),
                    float(rng.uniform(0.05, 0.3)),
                )
            else:
                world = lake
                zones = LAKE_ZONES[c]
                w = np.array([b - a for a, b in zones])
                lo, hi = zones[int(rng.choice(len(zones), p=w / w.sum()))]
                x, y = float(rng.uniform(lo, hi)), float(rng.uniform(-1.0, 1.0))
                if world.sediment(x, y).name != c:  # pragma: no cover - zones are inside
                    raise RuntimeError(f"lake zone of {c} at x={x} holds {world.sediment(x, y)}")
                depth = float(world.depth(x, y))
                pose = Pose(x, y, 0.2)
            ok = [r for r in RANGES_M if r >= 3.5 * depth][:2] or [RANGES_M[-1]]
            range_m = float(ok[int(rng.integers(len(ok)))])
            synth = EchoSynth(world, seed=int(rng.integers(2**31)))
            pings = np.array(
                [
                    synth.ping(
                        pose,
                        train_deg=0,
                        range_m=range_m,
                        n_samples=n_s,
                        gain_db=gain,
                        sway_deg=sway,
                    ).echo
                    for _ in range(n_pings)
                ]
            )
            v, _, d = scene_features(pings, range_m)
            xs.append(v)
            labels.append(c)
            ds.append(d)
    return np.array(xs), labels, np.array(ds)


def train_default() -> dict[str, np.ndarray]:
    """Refit the stored constants (module docstring): tanks seed 1, lakes seeds 10..14."""
    parts = [simulate_scenes("mesocosm", n_per_class=40, seed=1)]
    parts += [simulate_scenes("lake", n_per_class=10, seed=s) for s in range(10, 15)]
    envs = [["mesocosm"] * len(parts[0][1])] + [["lake"] * len(p[1]) for p in parts[1:]]
    return fit_classifier(
        np.vstack([p[0] for p in parts]),
        [lab for p in parts for lab in p[1]],
        np.concatenate([p[2] for p in parts]),
        [e for es in envs for e in es],
    )
