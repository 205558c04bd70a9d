"""A trained SB3 model as a predictor of :func:`wmr_gym.policies.run_policy`, with what it was
trained with: the observation features it was given (torque mode, :mod:`tune.rl.features`), the
observation normalisation and the map from its action to the env's action. All are plain data,
saved as ``policy.json`` beside ``model.zip`` (SB3's ``VecNormalize.save`` would pickle them;
nothing here loads a pickle of ours)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .features import ReferenceRates, features_from_dict

POLICY_FILE = "policy.json"
POLICY_FORMAT = 1


@dataclass(frozen=True)
class ObsNormalization:
    """SB3's ``VecNormalize`` observation map, ``clip((obs - mean) / sqrt(var + epsilon))``."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        scaled = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean.tolist(),
            "var": self.var.tolist(),
            "clip": self.clip,
            "epsilon": self.epsilon,
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> ObsNormalization:
        return cls(
            np.asarray(doc["mean"], dtype=np.float64),
            np.asarray(doc["var"], dtype=np.float64),
            float(doc["clip"]),
            float(doc["epsilon"]),
        )


@dataclass(frozen=True)
class GainsMap:
    """Gains scheduling around a centre: the policy's action a in [-1, 1]^k becomes the env's
    gains action ``centre + scale * a`` (normalised log-gain coordinates, ``Gains.denormalize``),
    so a = 0 is the controller with the centre's gains."""

    centre: np.ndarray
    scale: float

    def __call__(self, action: np.ndarray) -> np.ndarray:
        return self.centre + self.scale * np.clip(np.asarray(action, dtype=np.float64), -1, 1)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "gains", "centre": self.centre.tolist(), "scale": self.scale}


@dataclass(frozen=True)
class CubicTorques:
    """Torque mode: the policy's action a in [-1, 1]^2 becomes the env's torque action a^3, the
    full torque range with a resolution near zero that holding a speed or a curve needs (the
    wheels accelerate the robot by 62 m/s^2 and its yaw by 4300 rad/s^2 at 0.3 N m)."""

    def __call__(self, action: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(action, dtype=np.float64), -1, 1) ** 3

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "cubic"}


def action_map_from_dict(doc: dict[str, Any] | None) -> GainsMap | CubicTorques | None:
    """The action map a ``policy.json`` describes (None: the identity)."""
    if doc is None:
        return None
    if doc.get("kind") == "cubic":
        return CubicTorques()
    if doc.get("kind") == "gains":
        return GainsMap(np.asarray(doc["centre"], dtype=np.float64), float(doc["scale"]))
    raise ValueError(f"unknown action map {doc!r}")


class SB3Policy:
    """An SB3 model's deterministic action for an env observation: the observation extended by
    the features it was trained with (if any; ``episode_start`` must then mark each episode's
    first observation, as :func:`~wmr_gym.policies.run_policy` and SB3's ``evaluate_policy``
    do), normalised as in training, the model's deterministic action (SB3's
    ``predict(deterministic=True)``, computed by :class:`~tune.rl.forward.DeterministicActor` so
    that it is the same on every machine), and the action map it was trained with, if any. The
    weights are read when it is built."""

    def __init__(
        self,
        model: Any,
        normalization: ObsNormalization | None = None,
        action_map: Any = None,
        features: ReferenceRates | None = None,
        actor: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        from .forward import DeterministicActor

        self.model = model
        self.normalization = normalization
        self.action_map = action_map
        self.features = features
        # the model's actor, or any map from (normalised) observations, one or a batch (B, n),
        # to their actions, one or (B, k)
        self.actor = DeterministicActor.from_model(model) if actor is None else actor

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if not deterministic:
            raise ValueError("SB3Policy gives the deterministic action only (deterministic=True)")
        obs = observation
        if self.features is not None:
            single = np.ndim(observation) == 1
            batch = np.atleast_2d(observation)
            starts = np.zeros(len(batch), dtype=bool) if episode_start is None else episode_start
            obs = self.features(batch, starts)
            obs = obs[0] if single else obs
        obs = obs if self.normalization is None else self.normalization(obs)
        action = self.actor(np.asarray(obs))  # one observation, or a batch of one per row
        if self.action_map is not None:
            action = self.action_map(action)
        return action, state


def policy_text(doc: dict[str, Any]) -> str:
    """The text of ``policy.json``; ValueError or TypeError for a value JSON cannot hold (a
    non-finite number, an object), before anything is written."""
    return json.dumps({"format": POLICY_FORMAT, **doc}, indent=2, allow_nan=False) + "\n"


def read_policy_file(model_path: str | os.PathLike) -> dict[str, Any]:
    """The ``policy.json`` beside ``model_path``, checked; ValueError naming what is wrong."""
    path = Path(model_path).parent / POLICY_FILE
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{os.fspath(path)!r} is missing (written by 'rl train')") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{os.fspath(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != POLICY_FORMAT:
        raise ValueError(f"{os.fspath(path)!r} is not a policy file of format {POLICY_FORMAT}")
    for key in ("algo", "env", "controller", "eval_kwargs"):
        if key not in doc:
            raise ValueError(f"{os.fspath(path)!r} lacks {key!r}")
    for key in ("normalization", "action_map", "features"):
        part = doc.get(key)
        if part is not None and not _finite_numbers(part):
            raise ValueError(f"{os.fspath(path)!r}: {key} holds a non-finite number")
    return doc


def _finite_numbers(doc: Any) -> bool:
    if isinstance(doc, dict):
        return all(_finite_numbers(v) for v in doc.values())
    if isinstance(doc, list):
        return all(_finite_numbers(v) for v in doc)
    if isinstance(doc, bool):
        return True
    if isinstance(doc, (int, float)):
        return math.isfinite(doc)
    return True


def policy_from_files(model_path: str | os.PathLike) -> tuple[SB3Policy, dict[str, Any]]:
    """Load ``model_path`` (an SB3 zip) and its ``policy.json``: the predictor and the document."""
    import torch

    from .algos import algo_class

    torch.set_num_threads(1)  # a small MLP: more threads only wait for each other (85 ms a step)
    doc = read_policy_file(model_path)
    model = algo_class(doc["algo"]).load(os.fspath(model_path), device="cpu")
    norm = doc.get("normalization")
    policy = SB3Policy(
        model,
        None if norm is None else ObsNormalization.from_dict(norm),
        action_map_from_dict(doc.get("action_map")),
        features_from_dict(doc.get("features")),
    )
    return policy, doc


def load_policy(model: str | os.PathLike):
    """The predictor and ``policy.json`` of ``model``; InputError naming what is wrong."""
    path = Path(model)
    if not path.is_file():
        raise InputError(f"MODEL.zip {os.fspath(model)!r} is not a file")
    try:
        return policy_from_files(path)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001  (SB3's loader raises anything for a bad zip)
        raise InputError(
            f"MODEL.zip {os.fspath(model)!r} is not a stable-baselines3 model of its "
            f"policy.json: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
        ) from None
