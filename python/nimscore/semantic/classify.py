"""A small sediment classifier on echo line-shape features (seed §6.2).

Each scene (a set of pings of one patch of bed) is summarised by the median,
over its pings, of five features of :func:`~nimscore.semantic.features.echo_features`:

``roughness``
    share of the first echo's energy in its tail (sand, rock: high);
``log10 width_m``
    line thickness;
``log10 hardness``
    second echo over first (clay, rock: strong multiples);
``log10 comb_contrast``
    how clean and regular the multiples are (clay: high; sand: smeared);
``log10 first``
    first-echo energy ``e_front + e1`` (mud: weak). Gain-dependent: trained
    over 8..16 dB start gain.

A Gaussian naive Bayes model (one mean and one standard deviation per class
and feature, equal priors) gives the posterior of each class; a feature that
is NaN for the scene (e.g. no room for the multiples) is left out of the
likelihood. The label is ``"unknown"`` when the top posterior is below
:data:`MIN_CONFIDENCE`, when fewer than half the pings have a bottom, or when
the scene lies outside the training range: a feature outside the training
``[min, max]`` widened by :data:`RANGE_MARGIN` standard deviations, or more
than :data:`MAX_Z` standard deviations from the winning class' mean.

The constants below were produced by :func:`fit_classifier` on simulated
mesocosms (:func:`simulate_scenes`): sand, clay, mud and rock tanks 0.5..1.5 m
deep, the head 0.05..0.3 m under the surface, gain 8..16 dB, sway 0..2 deg,
16 pings a scene, range 5 m.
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
]

log = logging.getLogger(__name__)

#: Class labels, in the order of the parameter tables.
CLASSES: tuple[str, ...] = ("sand", "clay", "mud", "rock")
#: Scene features, in the order of the parameter tables.
SCENE_FEATURES: tuple[str, ...] = ("roughness", "width", "hardness", "contrast", "first")
#: Below this posterior the label is "unknown".
MIN_CONFIDENCE = 0.6
#: Widening (in pooled class standard deviations) of the training range.
RANGE_MARGIN = 3.0
#: Largest distance (standard deviations) from the winning class' mean, per feature.
MAX_Z = 6.0

# --- fitted parameters (fit_classifier(simulate_scenes(...)), see module docstring) ---
MEANS = np.array(
    [
        [0.5093, -0.8129, -0.6417, 1.7003, 3.3947],
        [0.0784, -1.0672, -0.3929, 2.7605, 3.1404],
        [0.4968, -0.9628, -1.0663, 0.0277, 3.2219],
        [0.6005, -0.6994, -0.1182, 1.1479, 3.5082],
    ]
)
STDS = np.array(
    [
        [0.0626, 0.0651, 0.1748, 0.2245, 0.0651],
        [0.0506, 0.0275, 0.2230, 0.1682, 0.0275],
        [0.0813, 0.1303, 0.3669, 0.0912, 0.1567],
        [0.0622, 0.0681, 0.0731, 0.2975, 0.0681],
    ]
)
FEATURE_MIN = np.array([0.0086, -1.1806, -1.6802, -0.1193, 2.9271])
FEATURE_MAX = np.array([0.6954, -0.5886, 0.0203, 3.1510, 3.6190])
# --- end of fitted parameters ---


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


def scene_features(pings_2d: np.ndarray, range_m: float) -> tuple[np.ndarray, float]:
    """Scene feature vector (:data:`SCENE_FEATURES`) and the share of pings with a bottom.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Pings of one scene.
    range_m : float
        Range setting.

    Returns
    -------
    tuple of numpy.ndarray (5,) and float
        Medians over pings (NaN where no ping has the feature), bottom share.
    """
    f = echo_features(pings_2d, range_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols = np.stack(
            [
                f["roughness"],
                np.log10(f["width_m"]),
                np.log10(f["hardness"]),
                np.log10(f["comb_contrast"]),
                np.log10(f["e_front"] + f["e1"]),
            ],
            axis=1,
        )
    cols[~np.isfinite(cols)] = np.nan
    share = float(np.mean(np.isfinite(f["bottom_index"])))
    out = np.full(cols.shape[1], np.nan)
    for j in range(cols.shape[1]):  # loop over the 5 features, not the pings
        v = cols[:, j]
        if np.any(np.isfinite(v)):
            out[j] = float(np.nanmedian(v))
    return out, share


def _posterior(x: np.ndarray, means: np.ndarray, stds: np.ndarray) -> np.ndarray:
    use = np.isfinite(x)
    if not np.any(use):
        return np.full(len(means), np.nan)
    z = (x[None, use] - means[:, use]) / stds[:, use]
    ll = -0.5 * np.sum(z**2, axis=1) - np.sum(np.log(stds[:, use]), axis=1)
    ll -= ll.max()
    p = np.exp(ll)
    return p / p.sum()


def classify_sediment(pings_2d: np.ndarray, range_m: float) -> SedimentResult:
    """Classify the bed under a set of pings as sand, clay, mud, rock or unknown.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Downward pings of one patch of bed (a few to a few tens).
    range_m : float
        Range setting of the pings; it should leave room for two multiples
        (about 3.5 x the depth) or the multiple features are left out.

    Returns
    -------
    SedimentResult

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
    x, share = scene_features(pings_2d, range_m)
    feats = dict(zip(SCENE_FEATURES, (float(v) for v in x), strict=True))
    feats["bottom_share"] = share
    post = _posterior(x, MEANS, STDS)
    if share < 0.5 or not np.all(np.isfinite(post)):
        return SedimentResult("unknown", 0.0, feats, dict.fromkeys(CLASSES, 0.0))
    k = int(np.argmax(post))
    conf = float(post[k])
    use = np.isfinite(x)
    pooled = np.sqrt(np.mean(STDS**2, axis=0))
    lo = FEATURE_MIN - RANGE_MARGIN * pooled
    hi = FEATURE_MAX + RANGE_MARGIN * pooled
    out_of_range = bool(np.any((x[use] < lo[use]) | (x[use] > hi[use])))
    too_far = bool(np.any(np.abs((x[use] - MEANS[k, use]) / STDS[k, use]) > MAX_Z))
    label = CLASSES[k]
    if conf < MIN_CONFIDENCE or out_of_range or too_far:
        log.debug(
            "unknown: best %s p=%.2f out_of_range=%s too_far=%s", label, conf, out_of_range, too_far
        )
        label = "unknown"
    return SedimentResult(label, conf, feats, dict(zip(CLASSES, map(float, post), strict=True)))


def fit_classifier(
    x: np.ndarray, labels: Sequence[str], *, min_std: float = 0.02
) -> dict[str, np.ndarray]:
    """Fit the naive-Bayes parameters from scene features.

    Parameters
    ----------
    x : numpy.ndarray, shape (n_scenes, 5)
        Scene features (:func:`scene_features`); NaN entries are ignored.
    labels : sequence of str
        Class of each scene, each in :data:`CLASSES`.
    min_std : float
        Floor of every standard deviation.

    Returns
    -------
    dict
        ``MEANS`` and ``STDS`` (4 x 5), ``FEATURE_MIN`` and ``FEATURE_MAX``
        (5,): paste them into this module to update it.
    """
    x = np.asarray(x, dtype=np.float64)
    lab = np.asarray(labels)
    if x.ndim != 2 or x.shape[1] != len(SCENE_FEATURES) or len(lab) != len(x):
        raise InputError("x", f"must be (n_scenes, {len(SCENE_FEATURES)}) with one label each")
    bad = set(lab.tolist()) - set(CLASSES)
    if bad:
        raise InputError("labels", f"unknown classes {sorted(bad)}")
    means = np.zeros((len(CLASSES), x.shape[1]))
    stds = np.ones_like(means)
    for i, c in enumerate(CLASSES):
        xc = x[lab == c]
        if len(xc) < 2:
            raise InputError("labels", f"need >= 2 scenes of {c!r}")
        means[i] = np.nanmean(xc, axis=0)
        stds[i] = np.maximum(np.nanstd(xc, axis=0), min_std)
    return {
        "MEANS": means,
        "STDS": stds,
        "FEATURE_MIN": np.nanmin(x, axis=0),
        "FEATURE_MAX": np.nanmax(x, axis=0),
    }


def simulate_scenes(
    kind: str = "mesocosm",
    *,
    n_per_class: int = 20,
    n_pings: int = 16,
    seed: int = 0,
    depths: tuple[float, float] = (0.5, 1.5),
    gains: tuple[float, float] = (8.0, 16.0),
) -> tuple[np.ndarray, list[str]]:
    """Scene features and labels of simulated scenes (training and validation data).

    Parameters
    ----------
    kind : {"mesocosm", "lake"}
        ``"mesocosm"``: one-sediment tanks ``depths`` deep, range 5 m.
        ``"lake"``: :meth:`World.lake(seed) <nimscore.sim.World.lake>` at
        positions well inside each sediment's zone (sand 1..4 m, clay
        21..27 m, mud 33..50 m, rock 59..66 m), the head 0.2 m deep, range
        the 852 setting of at least 3.5 x the depth.
    n_per_class, n_pings : int
        Scenes per class and pings per scene.
    seed : int
        Seeds the scene draws and the synthesiser.
    depths, gains : tuple of float
        Ranges of tank depth (m, mesocosm only) and start gain (dB).

    Returns
    -------
    tuple of numpy.ndarray (n_scenes, 5) and list of str
    """
    from ..sim import EchoSynth, Pose, World

    rng = np.random.default_rng(seed)
    xs, labels = [], []
    zones = {"sand": (1.0, 4.0), "clay": (21.0, 27.0), "mud": (33.0, 50.0), "rock": (59.0, 66.0)}
    lake = World.lake(seed) if kind == "lake" else None
    for c in CLASSES:
        for _ in range(n_per_class):
            gain = float(rng.uniform(*gains))
            sway = float(rng.uniform(0.0, 2.0))
            if lake is None:
                depth = float(rng.uniform(*depths))
                world = World.mesocosm(c, depth_m=depth)
                pose = Pose(
                    float(rng.uniform(-0.1, 0.1)),
                    float(rng.uniform(-0.1, 0.1)),
                    float(rng.uniform(0.05, 0.3)),
                )
                range_m = 5.0
            else:
                world = lake
                x = float(rng.uniform(*zones[c]))
                depth = float(world.depth(x))
                pose = Pose(x, float(rng.uniform(-1.0, 1.0)), 0.2)
                range_m = next(r for r in (5.0, 10.0, 20.0, 30.0) if r >= 3.5 * depth)
            synth = EchoSynth(world, seed=int(rng.integers(2**31)))
            pings = np.array(
                [
                    synth.ping(pose, train_deg=0, range_m=range_m, gain_db=gain, sway_deg=sway).echo
                    for _ in range(n_pings)
                ]
            )
            xs.append(scene_features(pings, range_m)[0])
            labels.append(c)
    return np.array(xs), labels
