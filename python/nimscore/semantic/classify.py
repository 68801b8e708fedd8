"""A small sediment classifier on echo line-shape features (seed §6.2): the model and inference.

Each scene (a set of pings of one patch of bed) is summarised by eight
features computed in windows expressed in METRES (not samples), with energies
integrated over metres (``sum(echo**2) * h``), so that the range setting and
the number of samples per ping (the sample spacing ``h``) drop out
(:mod:`nimscore.semantic.scene`: their definitions and windows).

The features drift with depth (beam footprint, spreading of the scattered
share on each bounce, the slope of the bed in a lake) and move together with
the unknown gain (every level, and the saturation, rise with it), so the
model is a quadratic discriminant (full-covariance Gaussian) whose class
means are LINEAR in ``log10 D``, with three components per class
(:data:`ENVIRONMENTS`): tanks (flat beds, the head near the surface), lake
positions (sloping, undulating beds, the head near the surface) and the same
lake positions from the head lowered to half the depth as the survey lowers
it (:mod:`nimscore.survey`; the multiples often out of range). The
correlations are shrunk by :data:`~nimscore.semantic.fit.SHRINKAGE` towards the identity and fitted
pairwise over the scenes that have both features; a feature that fewer than
:data:`~nimscore.semantic.fit.MIN_SCENES` of a component's scenes have is modelled for it as broad
(mean and 3 x the spread of all scenes) and uncorrelated; a component whose
scenes span less than :data:`~nimscore.semantic.fit.MIN_DEPTH_SPAN` decades of depth gets constant
means (no depth trend fitted on too short a lever). A component is only
used within the log-depth range it was fitted on, widened by
:data:`DEPTH_MARGIN` (no extrapolation of the depth trend). Classes have
equal priors, the components of a class equal weights; the posterior of a
class is the sum of its components'.

The label is ``"unknown"`` when fewer than half the pings have a bottom, when
no component covers the scene's depth, when the top class posterior is below
:data:`MIN_CONFIDENCE` (the label would more likely be wrong than right), or
when the scene is out of distribution: its squared Mahalanobis distance
``d2`` to the most likely component of the winning class, over the ``k``
features it has, lies beyond :data:`MAX_Z` standard normal deviates in the
Wilson-Hilferty approximation of the chi-square law,
``((d2 / k)**(1/3) - 1 + 2 / (9 k)) / sqrt(2 / (9 k)) > MAX_Z``.

The constants (:mod:`nimscore.semantic.params`) were produced by
:func:`~nimscore.sim.training.train_default`
(:func:`~nimscore.semantic.fit.fit_classifier` on
:func:`~nimscore.sim.training.simulate_pings` scenes): 40 mesocosm scenes a
class on each of seeds 1..3 (tanks 0.5..6 m deep, log-uniform, the head
0.05..0.3 m under the surface) and 10 lake and 10 payload scenes a class on
each of ``World.lake(10..19)``; every scene: gain 8..16 dB, sway 0..2 deg,
252 or 500 samples; 12 pings (payload: 5, as the survey takes), the range as
:func:`~nimscore.sim.training.simulate_pings` says. The choices (features,
:data:`~nimscore.semantic.fit.SHRINKAGE`, :data:`MIN_CONFIDENCE`, :data:`MAX_Z`,
:data:`DEPTH_MARGIN`) were made on
validation scenes (tanks seeds 7, 8, 9, 11; lakes 5..9), never on the
held-out ones of ``tests/test_semantic.py`` (tanks seed 202, lake 4).

Examples
--------
>>> import numpy as np
>>> classify_sediment(np.ones((8, 500), np.uint8), 5.0).label
'unknown'
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .params import PARAMS
from .scene import SCENE_FEATURES, scene_features

__all__ = [
    "CLASSES",
    "ENVIRONMENTS",
    "SCENE_FEATURES",
    "SedimentResult",
    "classify_sediment",
    "scene_features",
]

log = logging.getLogger(__name__)

#: Class labels, in the order of the posterior.
CLASSES: tuple[str, ...] = ("sand", "clay", "mud", "rock")
#: Environments: one mixture component per class and environment.
ENVIRONMENTS: tuple[str, ...] = ("mesocosm", "lake", "payload")
#: Below this posterior the label is "unknown".
MIN_CONFIDENCE = 0.5
#: Out-of-distribution limit (standard normal deviates of the Mahalanobis distance).
MAX_Z = 7.0
#: Widening (log10 m) of each component's training depth range.
DEPTH_MARGIN = 0.2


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
        The scene features (:data:`SCENE_FEATURES`), the share of pings with
        a bottom (``"bottom_share"``) and the log10 bed range (``"log_depth"``).
    posterior : dict of str to float
        Posterior of every class.
    """

    label: str
    confidence: float
    features: dict[str, float]
    posterior: dict[str, float]


def _covariances(params: dict[str, np.ndarray]) -> np.ndarray:
    """Component covariances (n_components, F, F) from ``STDS`` and ``CORRELATION``."""
    sd = params["STDS"]
    return params["CORRELATION"] * sd[:, :, None] * sd[:, None, :]


def _component_fit(
    x: np.ndarray, log_depth: float, params: dict[str, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Log-likelihood and squared Mahalanobis distance of ``x`` under each component.

    NaN features are left out (marginal Gaussian of the others); a component
    whose depth range (widened by :data:`DEPTH_MARGIN`) misses ``log_depth``
    gets ``-inf``. Both are NaN for every component without a usable feature.
    """
    pr = PARAMS if params is None else params
    n_c = len(pr["INTERCEPT"])
    use = np.isfinite(x)
    if not np.any(use) or not np.isfinite(log_depth):
        return np.full(n_c, np.nan), np.full(n_c, np.nan)
    mu = pr["INTERCEPT"] + pr["SLOPE"] * log_depth
    cov = _covariances(pr)[:, use][:, :, use]
    r = x[None, use] - mu[:, use]
    d2 = np.einsum("ci,ci->c", r, np.linalg.solve(cov, r[:, :, None])[:, :, 0])
    ll = -0.5 * d2 - 0.5 * np.linalg.slogdet(cov)[1]
    lo, hi = pr["LOG_DEPTH_RANGE"][:, 0], pr["LOG_DEPTH_RANGE"][:, 1]
    inside = (log_depth >= lo - DEPTH_MARGIN) & (log_depth <= hi + DEPTH_MARGIN)
    return np.where(inside, ll, -np.inf), d2


def _posterior(
    x: np.ndarray, log_depth: float, params: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Class posterior (:data:`CLASSES` order; NaN when no usable feature or component)."""
    ll, _ = _component_fit(x, log_depth, params)
    if not np.all(np.isfinite(ll) | (ll == -np.inf)) or not np.any(np.isfinite(ll)):
        return np.full(len(CLASSES), np.nan)
    p = np.exp(ll - ll.max()).reshape(len(CLASSES), len(ENVIRONMENTS))  # equal priors
    pc = p.sum(axis=1)
    return pc / pc.sum()


def _wilson_hilferty(d2: float, k: int) -> float:
    """Standard normal deviate of a chi-square(``k``) value ``d2`` (Wilson-Hilferty)."""
    v = 2.0 / (9.0 * k)
    return ((d2 / k) ** (1.0 / 3.0) - 1.0 + v) / math.sqrt(v)


def classify_sediment(pings_2d: np.ndarray, range_m: float) -> SedimentResult:
    """Classify the bed under a set of pings as sand, clay, mud, rock or unknown.

    Parameters
    ----------
    pings_2d : numpy.ndarray, shape (n_pings, n_samples)
        Downward pings of one patch of bed (a few to a few tens).
    range_m : float
        Range setting of the pings; it should leave room for the third echo
        (about 3.5 x the depth) or the multiple features are left out.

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
    ll, d2 = _component_fit(x, log_depth)
    comps = np.arange(len(ENVIRONMENTS)) + k * len(ENVIRONMENTS)
    c = int(comps[np.argmax(ll[comps])])
    z = _wilson_hilferty(float(d2[c]), int(np.sum(np.isfinite(x))))
    label = CLASSES[k]
    if conf < MIN_CONFIDENCE or z > MAX_Z:
        log.debug(
            "unknown: best %s p=%.2f, z=%.1f from %s",
            label,
            conf,
            z,
            ENVIRONMENTS[c % len(ENVIRONMENTS)],
        )
        label = "unknown"
    return SedimentResult(label, conf, feats, dict(zip(CLASSES, map(float, post), strict=True)))
