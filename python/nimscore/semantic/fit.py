"""Fitting the sediment classifier (:mod:`nimscore.semantic.classify`) to scene features.

:func:`fit_classifier` turns scene features, labels, depths and environments
into the parameter tables of :mod:`nimscore.semantic.params`; the scenes
themselves are simulated by :mod:`nimscore.sim.training`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import validate
from ..errors import InputError
from .classify import CLASSES, ENVIRONMENTS
from .scene import SCENE_FEATURES

__all__ = ["MIN_DEPTH_SPAN", "MIN_SCENES", "SHRINKAGE", "fit_classifier"]

#: Covariance shrinkage towards the diagonal (0: sample covariance, 1: naive Bayes).
SHRINKAGE = 0.2
#: Fewest scenes of a component with a feature (or pair of features) to fit it on.
MIN_SCENES = 10
#: Narrowest log10-depth range (decades) of a component's scenes to fit a depth trend on.
MIN_DEPTH_SPAN = 0.1


def fit_classifier(
    x: np.ndarray,
    labels: Sequence[str],
    log_depth: np.ndarray,
    environments: Sequence[str],
    *,
    min_std: float = 0.01,
    shrinkage: float = SHRINKAGE,
) -> dict[str, np.ndarray]:
    """Fit the depth-linear full-covariance Gaussian mixture from scene features.

    For each component (class x environment) and feature, the mean is fitted
    by least squares on ``[1, log_depth]`` (on ``[1]`` when the component's
    depths span less than :data:`MIN_DEPTH_SPAN`) over the scenes that have
    the feature (a feature fewer than :data:`MIN_SCENES` have: the mean and
    3 x the standard deviation of all scenes, uncorrelated); the correlation
    of two features' residuals over the scenes that have both
    (pairwise-complete), shrunk towards the identity by ``shrinkage`` and, if
    that is not enough, its eigenvalues raised to 1e-3.

    Parameters
    ----------
    x : numpy.ndarray, shape (n_scenes, 8)
        Scene features (:func:`scene_features`), NaN where missing.
    labels : sequence of str
        Class of each scene, each in :data:`CLASSES`.
    log_depth : numpy.ndarray, shape (n_scenes,)
        ``log10`` bed range of each scene (:func:`scene_features`); scenes
        without one are not used.
    environments : sequence of str
        Environment of each scene, each in :data:`ENVIRONMENTS`.
    min_std : float
        Floor of every standard deviation.
    shrinkage : float
        Weight of the identity in the shrunk correlation, in [0, 1].

    Returns
    -------
    dict
        ``INTERCEPT``, ``SLOPE``, ``STDS`` (12 x 8: component = class x
        environment, class-major; feature), ``CORRELATION`` (12 x 8 x 8) and
        ``LOG_DEPTH_RANGE`` (12 x 2): paste them into
        :mod:`nimscore.semantic.params` to update it.

    Raises
    ------
    InputError
        Bad shapes, unknown labels or environments, or fewer than 8 scenes
        of a component with a feature (or a pair of features).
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
    validate.in_range("shrinkage", shrinkage, 0.0, 1.0)
    n_c = len(CLASSES) * len(ENVIRONMENTS)
    icpt, slope, stds = np.zeros((n_c, n_f)), np.zeros((n_c, n_f)), np.ones((n_c, n_f))
    corr = np.tile(np.eye(n_f), (n_c, 1, 1))
    depth_range = np.zeros((n_c, 2))
    for i, c in enumerate(CLASSES):
        for j, e in enumerate(ENVIRONMENTS):
            row = i * len(ENVIRONMENTS) + j
            m = (lab == c) & (env == e) & np.isfinite(d)
            xm, dm = x[m], d[m]
            have = np.isfinite(xm)
            rare = np.sum(have, axis=0) < MIN_SCENES
            have[:, rare] = False
            pairs = have.T.astype(np.int64) @ have.astype(np.int64)
            if len(dm) < MIN_SCENES or np.all(rare):
                raise InputError("labels", f"need >= {MIN_SCENES} scenes of {c!r} in {e!r}")
            res = np.zeros_like(xm)
            span = np.ptp(dm) >= MIN_DEPTH_SPAN
            for f in np.flatnonzero(~rare):
                v = have[:, f]
                a = np.stack([np.ones(np.sum(v)), dm[v] if span else np.zeros(np.sum(v))], axis=1)
                beta = np.linalg.lstsq(a, xm[v, f], rcond=None)[0]
                icpt[row, f], slope[row, f] = beta
                res[v, f] = xm[v, f] - a @ beta
            with np.errstate(divide="ignore", invalid="ignore"):
                sd = np.maximum(np.sqrt(np.sum(res**2, axis=0) / np.diag(pairs)), min_std)
                r = np.where(pairs >= MIN_SCENES, (res.T @ res / pairs) / np.outer(sd, sd), 0.0)
            # a feature the component rarely has: broad (all scenes, 3 x spread), uncorrelated
            icpt[row, rare] = np.nanmean(x[:, rare], axis=0)
            sd[rare] = 3.0 * np.nanstd(x[:, rare], axis=0)
            r = (1.0 - shrinkage) * np.clip(r, -1.0, 1.0) + shrinkage * np.eye(n_f)
            np.fill_diagonal(r, 1.0)
            w, v = np.linalg.eigh(r)
            if w.min() < 1e-3:
                r = (v * np.maximum(w, 1e-3)) @ v.T
                r /= np.sqrt(np.outer(np.diag(r), np.diag(r)))
            corr[row], stds[row] = r, sd
            depth_range[row] = dm.min(), dm.max()
    return {
        "INTERCEPT": icpt,
        "SLOPE": slope,
        "STDS": stds,
        "CORRELATION": corr,
        "LOG_DEPTH_RANGE": depth_range,
    }
