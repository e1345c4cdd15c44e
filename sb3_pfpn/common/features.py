"""Fixed (parameter-free) state features for linear policies: tile coding and radial basis functions.

Both are SB3 ``BaseFeaturesExtractor`` subclasses, so they plug into any policy through
``policy_kwargs=dict(features_extractor_class=TileCoding, features_extractor_kwargs=dict(...))``.
Ranges come from the observation space; when it is unbounded, pass ``low``/``high``.

Zoo YAML ``policy_kwargs`` strings are ``eval``-ed inside rl_zoo3, where these classes are not
in scope, so policies that call :func:`resolve_features_extractor` (the DPG policies) also take
the extractor by name: ``features_extractor_class='TileCoding'`` (a key of
:data:`FEATURES_EXTRACTORS`) or a dotted path such as ``'my_package.features.MyExtractor'``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor

__all__ = [
    "FEATURES_EXTRACTORS",
    "RBFFeatures",
    "TileCoding",
    "auto_features",
    "observation_range",
    "resolve_features_extractor",
]


def observation_range(
    observation_space: gym.Space, low: float | Sequence[float] | None, high: float | Sequence[float] | None, owner: str
) -> tuple[np.ndarray, np.ndarray]:
    """The range to lay features over: ``low``/``high`` when given, else the Box bounds.

    :param observation_space: a 1-D ``spaces.Box``
    :param low: lower bounds overriding the space's, scalar or ``(d,)``
    :param high: upper bounds overriding the space's, scalar or ``(d,)``
    :param owner: the extractor's name, for messages
    :return: ``low`` and ``high`` as float64 arrays ``(d,)``
    """
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise TypeError(f"{owner} needs a 1-D Box observation space, got {observation_space!r}")
    d = observation_space.shape[0]
    try:
        lo = np.broadcast_to(np.asarray(observation_space.low if low is None else low, dtype=np.float64), (d,)).copy()
        hi = np.broadcast_to(np.asarray(observation_space.high if high is None else high, dtype=np.float64), (d,)).copy()
    except ValueError as err:
        raise ValueError(
            f"{owner}: low/high must be scalars or arrays of the observation size {d}, got low={low!r}, high={high!r}"
        ) from err
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(
            f"{owner} lays its features over the observation range, but it is unbounded (low={lo}, high={hi}). "
            "Pass features_extractor_kwargs=dict(low=..., high=...) with finite values."
        )
    if np.any(hi <= lo):
        raise ValueError(f"{owner}: the observation range is empty in some dimension (low={lo}, high={hi}).")
    return lo, hi


class TileCoding(BaseFeaturesExtractor):
    """Dense tile coding: ``n_tilings`` grids of ``n_tiles`` tiles per dimension, one active tile each.

    Tiling ``t`` is shifted by ``t / n_tilings`` of a tile width times the asymmetric
    displacement ``(1, 3, 5, ...)`` per dimension (Miller & Glanz's recommendation, as in
    Sutton & Barto's tile coder); each grid has one extra tile per dimension so shifted
    grids still cover the range. Output: ``n_tilings * (n_tiles + 1)^d`` binary features
    with exactly ``n_tilings`` ones (scaled by ``1 / n_tilings`` when ``normalize``).

    :param observation_space: a 1-D Box
    :param n_tilings: number of tilings
    :param n_tiles: tiles per dimension per tiling
    :param low: lower bounds of the tiled range (default: the space's)
    :param high: upper bounds of the tiled range (default: the space's)
    :param normalize: divide by ``n_tilings`` so the features sum to 1
    """

    low: th.Tensor
    width: th.Tensor
    offsets: th.Tensor
    strides: th.Tensor
    base: th.Tensor

    def __init__(
        self,
        observation_space: gym.Space,
        n_tilings: int = 8,
        n_tiles: int = 8,
        low: float | Sequence[float] | None = None,
        high: float | Sequence[float] | None = None,
        normalize: bool = True,
    ) -> None:
        if n_tilings < 1 or n_tiles < 1:
            raise ValueError(f"TileCoding needs n_tilings >= 1 and n_tiles >= 1, got {n_tilings}, {n_tiles}")
        lo, hi = observation_range(observation_space, low, high, "TileCoding")
        d = lo.shape[0]
        per_tiling = (n_tiles + 1) ** d
        super().__init__(observation_space, features_dim=n_tilings * per_tiling)
        self.n_tilings, self.n_tiles, self.normalize = n_tilings, n_tiles, normalize
        width = (hi - lo) / n_tiles
        displacement = 2 * np.arange(d) + 1  # (1, 3, 5, ...)
        offsets = (np.arange(n_tilings)[:, None] * displacement[None, :] / n_tilings) % 1.0  # (T, d) in tiles
        self.register_buffer("low", th.as_tensor(lo, dtype=th.float32))
        self.register_buffer("width", th.as_tensor(width, dtype=th.float32))
        self.register_buffer("offsets", th.as_tensor(offsets, dtype=th.float32))
        self.register_buffer("strides", th.as_tensor((n_tiles + 1) ** np.arange(d), dtype=th.long))
        self.register_buffer("base", th.arange(n_tilings, dtype=th.long) * per_tiling)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """Features ``(B, n_tilings * (n_tiles + 1)^d)`` of observations ``(B, d)`` (clipped to the range)."""
        scaled = ((observations - self.low) / self.width).clamp(0.0, self.n_tiles - 1e-6)  # (B, d) in tiles
        tiles = th.floor(scaled.unsqueeze(1) + self.offsets).long().clamp_max(self.n_tiles)  # (B, T, d)
        index = (tiles * self.strides).sum(-1) + self.base  # (B, T)
        out = th.zeros(observations.shape[0], self.features_dim, device=observations.device)
        value = 1.0 / self.n_tilings if self.normalize else 1.0
        return out.scatter_(1, index, value)


class RBFFeatures(BaseFeaturesExtractor):
    """Gaussian radial basis functions on a regular grid of ``n_centers`` per dimension.

    ``phi_j(s) = exp(-||(s - c_j) / (sigma * spacing)||^2 / 2)``, normalised to sum to 1
    when ``normalize``. Output: ``n_centers^d`` features.

    :param observation_space: a 1-D Box
    :param n_centers: centres per dimension (>= 2)
    :param sigma: width in units of the grid spacing
    :param low: lower bounds of the grid (default: the space's)
    :param high: upper bounds of the grid (default: the space's)
    :param normalize: divide by the sum of the features
    """

    centers: th.Tensor
    scale: th.Tensor

    def __init__(
        self,
        observation_space: gym.Space,
        n_centers: int = 5,
        sigma: float = 1.0,
        low: float | Sequence[float] | None = None,
        high: float | Sequence[float] | None = None,
        normalize: bool = True,
    ) -> None:
        if n_centers < 2 or sigma <= 0:
            raise ValueError(f"RBFFeatures needs n_centers >= 2 and sigma > 0, got {n_centers}, {sigma}")
        lo, hi = observation_range(observation_space, low, high, "RBFFeatures")
        d = lo.shape[0]
        super().__init__(observation_space, features_dim=n_centers**d)
        grids = np.meshgrid(*[np.linspace(lo[i], hi[i], n_centers) for i in range(d)], indexing="ij")
        centers = np.stack([g.ravel() for g in grids], axis=-1)  # (C, d)
        self.normalize = normalize
        self.register_buffer("centers", th.as_tensor(centers, dtype=th.float32))
        self.register_buffer("scale", th.as_tensor(sigma * (hi - lo) / (n_centers - 1), dtype=th.float32))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """Features ``(B, n_centers^d)`` of observations ``(B, d)``."""
        z = (observations.unsqueeze(1) - self.centers) / self.scale  # (B, C, d)
        phi = th.exp(-0.5 * z.square().sum(-1))
        return phi / phi.sum(-1, keepdim=True).clamp_min(1e-12) if self.normalize else phi


#: Short names accepted for ``features_extractor_class`` (e.g. from zoo YAML).
FEATURES_EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {
    "TileCoding": TileCoding,
    "RBFFeatures": RBFFeatures,
    "FlattenExtractor": FlattenExtractor,
}


def resolve_features_extractor(spec: str | type[BaseFeaturesExtractor]) -> type[BaseFeaturesExtractor]:
    """The features extractor class named by ``spec``.

    :param spec: a ``BaseFeaturesExtractor`` subclass (returned as is), a key of
        :data:`FEATURES_EXTRACTORS` (``"TileCoding"``, ``"RBFFeatures"``, ``"FlattenExtractor"``)
        or a dotted path ``"package.module.ClassName"``
    :return: the class
    :raises ValueError: for an unknown name or a path that does not import
    :raises TypeError: when the result is not a ``BaseFeaturesExtractor`` subclass
    """
    cls: object = spec
    if isinstance(spec, str):
        if spec in FEATURES_EXTRACTORS:
            cls = FEATURES_EXTRACTORS[spec]
        elif "." in spec:
            module_name, _, attr = spec.rpartition(".")
            try:
                cls = getattr(importlib.import_module(module_name), attr)
            except (ImportError, AttributeError) as err:
                raise ValueError(f"features_extractor_class={spec!r} does not import: {err}") from err
        else:
            raise ValueError(
                f"Unknown features_extractor_class {spec!r}: use one of {sorted(FEATURES_EXTRACTORS)}, "
                "a dotted path 'package.module.ClassName' or the class itself"
            )
    if not (isinstance(cls, type) and issubclass(cls, BaseFeaturesExtractor)):
        raise TypeError(f"features_extractor_class must be a BaseFeaturesExtractor subclass, got {cls!r}")
    return cls


#: Largest observation size that :func:`auto_features` tiles (8 tilings of 7^d tiles: 19 208 features at d = 4).
AUTO_TILE_MAX_DIM = 4


def auto_features(observation_space: gym.Space) -> tuple[type[BaseFeaturesExtractor], dict[str, object]]:
    """Fixed features for a linear policy, chosen from the observation space (``features_extractor_class="auto"``).

    - A 1-D Box with finite bounds and at most :data:`AUTO_TILE_MAX_DIM` dimensions (Pendulum-v1,
      MountainCarContinuous-v0, the puddle world): :class:`TileCoding` with 8 tilings of 6 tiles
      per dimension over the bounds, the DPG paper's kind of features;
    - anything else (unbounded boxes such as PyBullet's, more dimensions): the raw observation
      (``FlattenExtractor``), i.e. a linear controller.

    :param observation_space: the policy's observation space
    :return: the extractor class and its keyword arguments
    """
    if (
        isinstance(observation_space, gym.spaces.Box)
        and len(observation_space.shape) == 1
        and observation_space.shape[0] <= AUTO_TILE_MAX_DIM
        and np.all(np.isfinite(observation_space.low))
        and np.all(np.isfinite(observation_space.high))
        and np.all(observation_space.high > observation_space.low)
    ):
        return TileCoding, {"n_tilings": 8, "n_tiles": 6}
    return FlattenExtractor, {}
