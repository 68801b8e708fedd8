"""Training data of the sediment classifier: simulated scenes, and the refit of its constants.

:func:`simulate_pings` draws scenes from the simulated worlds (tanks and the
lake), :func:`scene_table` reduces them to scene features and
:func:`train_default` refits :mod:`nimscore.semantic.params` (see
:mod:`nimscore.semantic.classify` for the recipe).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from ..errors import InputError
from ..semantic.classify import CLASSES, ENVIRONMENTS
from ..semantic.fit import fit_classifier
from ..semantic.payload import payload_depth_m
from ..semantic.scene import scene_features
from ..survey.depth import choose_setting
from .echo import EchoSynth, Pose
from .world import World

__all__ = ["LAKE_ZONES", "RANGES_M", "scene_table", "simulate_pings", "train_default"]

#: Lake zones (x ranges, m) of each sediment in ``World.lake``, 1 m inside the patch edges.
LAKE_ZONES: dict[str, tuple[tuple[float, float], ...]] = {
    "sand": ((1.0, 13.0), (69.0, 70.0)),
    "clay": ((21.0, 27.0),),
    "mud": ((15.0, 19.0), (29.0, 56.0)),
    "rock": ((58.0, 67.0),),
}
#: The 852 range settings (m) the scenes are drawn with.
RANGES_M: tuple[float, ...] = (5.0, 10.0, 20.0, 30.0)


def simulate_pings(
    kind: str = "mesocosm",
    *,
    n_per_class: int = 20,
    n_pings: int = 12,
    seed: int = 0,
    depths: tuple[float, float] = (0.5, 6.0),
    gains: tuple[float, float] = (8.0, 16.0),
) -> Iterator[tuple[np.ndarray, float, str]]:
    """Simulated scenes, one at a time: the pings, their range setting and the true class.

    Parameters
    ----------
    kind : {"mesocosm", "lake", "payload"}
        ``"mesocosm"``: one-sediment tanks ``depths`` deep (log-uniform),
        ``max(1, 1.2 x depth)`` m wide, the head 0.05..0.3 m deep.
        ``"lake"``: :meth:`World.lake(seed) <nimscore.sim.World.lake>` at
        positions 1 m inside each sediment's patch (:data:`LAKE_ZONES`),
        across ``y = -1..1`` m, the head 0.2 m deep; the truth is checked with
        ``world.sediment``. For both: range one of the two shortest
        :data:`RANGES_M` of at least 3.5 x the depth.
        ``"payload"``: the same lake positions seen from the head lowered as
        :class:`~nimscore.survey.depth.DepthProfiler` lowers it (half the
        depth, 0.4..3 m; 0.1 m where the water is shallower than 1.1 m), at
        the range it chooses for the bed range
        (:func:`~nimscore.survey.depth.choose_setting`): often no room for
        the multiples. Every scene: 252 or 500 samples, start gain uniform
        in ``gains``, sway uniform in 0..2 deg.
    n_per_class, n_pings : int
        Scenes per class (in :data:`CLASSES` order) and pings per scene.
    seed : int
        Seeds the scene draws, the lake and the synthesiser.
    depths, gains : tuple of float
        Ranges of tank depth (m, mesocosm only) and start gain (dB).

    Yields
    ------
    tuple of numpy.ndarray of uint8 (n_pings, n_samples), float and str
    """
    if kind not in ENVIRONMENTS:
        raise InputError("kind", f"must be one of {ENVIRONMENTS}, got {kind!r}")
    rng = np.random.default_rng(seed)
    lake = World.lake(seed) if kind != "mesocosm" else None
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
                pose = Pose(x, y, 0.2 if kind == "lake" else payload_depth_m(depth))
            if kind == "payload":
                range_m = float(choose_setting(depth - pose.z))
            else:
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
            yield pings, range_m, c


def scene_table(
    scenes: Iterable[tuple[np.ndarray, float, str]],
) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Scene features, labels and log10 depths of scenes (as :func:`simulate_pings` yields them).

    Returns
    -------
    tuple of numpy.ndarray (n_scenes, n_features), list of str and numpy.ndarray (n_scenes,)
        :func:`~nimscore.semantic.scene.scene_features` of every scene
        (features and log10 depth) and its class.
    """
    xs, labels, ds = [], [], []
    for pings, range_m, c in scenes:
        v, _, d = scene_features(pings, range_m)
        xs.append(v)
        labels.append(c)
        ds.append(d)
    return np.array(xs), labels, np.array(ds)


def train_default() -> dict[str, np.ndarray]:
    """Refit the stored constants (module docstring).

    Tanks seeds 1..3 (40 scenes a class each), lakes seeds 10..19 (10 scenes
    a class each, 12 pings) and the same lakes from the lowered head (10
    scenes a class each, 5 pings as the survey takes).
    """
    draws = [("mesocosm", 40, 12, s) for s in (1, 2, 3)]  # kind, per class, pings, seed
    draws += [("lake", 10, 12, s) for s in range(10, 20)]
    draws += [("payload", 10, 5, s) for s in range(10, 20)]
    parts = [
        (kind, scene_table(simulate_pings(kind, n_per_class=n, n_pings=p, seed=s)))
        for kind, n, p, s in draws
    ]
    return fit_classifier(
        np.vstack([p[0] for _, p in parts]),
        [lab for _, p in parts for lab in p[1]],
        np.concatenate([p[2] for _, p in parts]),
        [e for e, p in parts for _ in p[1]],
    )
