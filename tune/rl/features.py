"""Observation features of the policies: what the paper's kinematic law uses besides the env's
observation, computed outside the compiled env from the stream of observations, by one
implementation that training (:class:`tune.rl.train.ExtendedObservations`, a VecEnv wrapper)
and evaluation (:class:`tune.rl.policy.SB3Policy`) both call; and which entries of the env's
observation the policy is not given (``drop``).

The env's torque-mode observation is (e1, e2, sin e3, cos e3, v, omega, v_r, omega_r)
(:data:`wmr_gym.envs.observation.TRACKING_NAMES`). :data:`FEATURE_NAMES` are appended to it:

    ===========  ==================================================  =======
    name         value                                               unit
    ===========  ==================================================  =======
    v_error      v_r - v, the linear-velocity error                  m/s
    omega_error  omega_r - omega, the yaw-rate error                 rad/s
    v_r_dot      reference acceleration (v_r(t) - v_r(t - T)) / T    m/s^2
    omega_r_dot  (omega_r(t) - omega_r(t - T)) / T                   rad/s^2
    e3           heading error atan2(sin e3, cos e3), in [-pi, pi]   rad
    e1_fine      tanh(e1 / FINE_SCALE), in (-1, 1)                   1
    e2_fine      tanh(e2 / FINE_SCALE), in (-1, 1)                   1
    ===========  ==================================================  =======

T is the decision period; FINE_SCALE is the torque policy's fine scale, the gains policy's is
5 mm (:data:`tune.rl.config.OBSERVATION`). The fine position errors resolve the last
centimetres: the running normalisation scales e1 and e2 by their spread over whole episodes
(about 0.3 m, the starts are up to 2 m off), where 2 cm is a fifteenth of a unit;
tanh(e / 5 cm) spends its range there. The reference accelerations are backward differences of the
observation's own v_r and omega_r over one decision (0 on an episode's first decision, which has
no predecessor), so they need neither the scenario nor the time, and the single env and the
batch give the same numbers for the same observations: the difference from the exact derivative
is of order T times the reference's jerk (the references' periods are 6 s and more, T = 10 ms).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wmr_gym.envs.observation_names import GAINS_NAMES, OBS, TRACKING_NAMES

FEATURE_NAMES = ("v_error", "omega_error", "v_r_dot", "omega_r_dot", "e3", "e1_fine", "e2_fine")
FINE_SCALE = 0.05  # m: the position error where the fine features saturate
FEATURES_KIND = "reference-rates"


def feature_rows(
    obs: np.ndarray, previous: np.ndarray, period: float, fine_scale: float = FINE_SCALE
) -> np.ndarray:
    """The (B, len(FEATURE_NAMES)) features of the (B, n_obs) observations ``obs`` whose
    previous decision's observations are ``previous`` (a row equal to its ``obs`` row: no
    predecessor, zero reference accelerations); ``period`` [s] is the decision period and
    ``fine_scale`` [m] the fine errors' scale."""
    obs = np.asarray(obs, dtype=np.float64)
    previous = np.asarray(previous, dtype=np.float64)
    out = np.empty((obs.shape[0], len(FEATURE_NAMES)))
    out[:, 0] = obs[:, OBS.v_r] - obs[:, OBS.v]
    out[:, 1] = obs[:, OBS.omega_r] - obs[:, OBS.omega]
    out[:, 2] = (obs[:, OBS.v_r] - previous[:, OBS.v_r]) / period
    out[:, 3] = (obs[:, OBS.omega_r] - previous[:, OBS.omega_r]) / period
    out[:, 4] = _libm(math.atan2, obs[:, OBS.sin_e3], obs[:, OBS.cos_e3])
    out[:, 5] = _libm(math.tanh, obs[:, OBS.e1] / fine_scale)
    out[:, 6] = _libm(math.tanh, obs[:, OBS.e2] / fine_scale)
    return out


def _libm(func, *columns: np.ndarray) -> list[float]:
    """``func`` of each row of ``columns``, by the C library: numpy's own vectorised atan2 and
    tanh, which it takes on CPUs with AVX-512, round differently (see :mod:`tune.rl.forward`)."""
    return [func(*args) for args in zip(*(c.tolist() for c in columns), strict=True)]


class ReferenceRates:
    """The features ``names`` (of :func:`feature_rows`, in that order) for a batch of ``n``
    episodes run decision by decision: it remembers each member's last observation.

    :param n: members of the batch.
    :param period: decision period T [s].
    :param names: the features appended, a subsequence of :data:`FEATURE_NAMES`.
    :param fine_scale: the fine errors' scale [m].
    :param drop: entries of the env's observation (names of
        :data:`wmr_gym.envs.observation.GAINS_NAMES`) left out of the result.
    """

    def __init__(
        self,
        n: int,
        period: float,
        names: tuple[str, ...] = FEATURE_NAMES,
        fine_scale: float = FINE_SCALE,
        drop: tuple[str, ...] = (),
    ):
        unknown = [name for name in names if name not in FEATURE_NAMES]
        if unknown or list(names) != sorted(names, key=FEATURE_NAMES.index):
            raise ValueError(f"features must be a subsequence of {FEATURE_NAMES}, got {names}")
        if any(name not in GAINS_NAMES for name in drop):
            raise ValueError(f"dropped entries must be among {GAINS_NAMES}, got {drop}")
        if not fine_scale > 0:
            raise ValueError(f"fine_scale must be positive [m], got {fine_scale!r}")
        self.period = float(period)
        self.names = tuple(names)
        self.fine_scale = float(fine_scale)
        self.drop = tuple(drop)
        self._columns = [FEATURE_NAMES.index(name) for name in names]
        self.previous = np.zeros((n, len(TRACKING_NAMES)))

    def __call__(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """The observations ``obs`` (B, n_obs) with their features appended (float32); rows
        where ``starts`` (B,) bool is set are an episode's first observation."""
        obs = np.asarray(obs)
        starts = np.asarray(starts, dtype=bool).reshape(-1)
        rows = np.asarray(obs[:, : len(TRACKING_NAMES)], dtype=np.float64)
        if self.previous.shape != rows.shape:  # another batch size: every row starts afresh
            self.previous = rows
        previous = np.where(starts[:, None], rows, self.previous)
        extended = self.extend(obs, previous)
        self.previous = rows
        return extended

    def peek(self, obs: np.ndarray, members: np.ndarray) -> np.ndarray:
        """The extended observations of ``obs`` (one row per index of ``members``) following
        those members' last observations, without remembering them (an episode's terminal
        observation, whose successor is the next episode's first)."""
        return self.extend(obs, self.previous[members])

    def kept(self, n_obs: int) -> list[int]:
        """The columns of an ``n_obs``-wide env observation that the result keeps."""
        return [j for j in range(n_obs) if GAINS_NAMES[j] not in self.drop]

    def extend(self, obs: np.ndarray, previous: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        features = feature_rows(obs, previous, self.period, self.fine_scale)[:, self._columns]
        kept = obs if not self.drop else obs[:, self.kept(obs.shape[1])]
        return np.concatenate([kept, features], axis=1).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": FEATURES_KIND,
            "names": list(self.names),
            "period": self.period,
            "fine_scale": self.fine_scale,
            "drop": list(self.drop),
        }


def features_from_dict(doc: dict[str, Any] | None, n: int = 1) -> ReferenceRates | None:
    """The features a ``policy.json`` describes (None: the env's observation alone)."""
    if doc is None:
        return None
    if doc.get("kind") != FEATURES_KIND:
        raise ValueError(f"unknown observation features {doc!r}")
    return ReferenceRates(
        n,
        float(doc["period"]),
        tuple(doc["names"]),
        float(doc.get("fine_scale", FINE_SCALE)),
        tuple(doc.get("drop", ())),
    )
