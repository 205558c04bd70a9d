"""A trained SB3 policy's deterministic action, computed the same way on every machine.

torch's CPU kernels round a float32 matrix product differently on different processors (their
vector width sets the order of the sums), and the closed loop of a torque policy amplifies that
last-bit difference: the previous torque policy's final error on ``paper-origin`` was 0.0225 m
on the machine that trained it and 0.0082 m on an AMD EPYC, from the same weights. So the
evaluation does not call torch. :class:`DeterministicActor` takes the policy's weights (float32,
exact in float64) and evaluates its actor network in float64, each dot product summed in one
fixed order by a compiled loop that no vectorizer reorders, and squashes or clips the result as
SB3's ``predict(deterministic=True)`` does. Its actions equal SB3's to float32 precision
(tests/test_rl_forward.py) and do not depend on the CPU's vector instructions (tanh is the C
library's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from wmr_gym.jit import jit

# What a layer is: ("linear", transposed weights (in, out), bias (out,)), ("relu",), ("tanh",) or
# ("clip", low, high).
Layer = tuple


@jit
def dense(weights_t, bias, x):
    """x @ weights_t + bias for a batch x (B, in), weights_t (in, out): each entry summed over
    the inputs in index order (float64), from 0, then the bias added, whatever the batch. The
    loop over outputs is the innermost, so it vectorises without reordering any sum."""
    n, m = x.shape[0], weights_t.shape[1]
    out = np.zeros((n, m))
    for b in range(n):
        for j in range(weights_t.shape[0]):
            xj = x[b, j]
            for i in range(m):
                out[b, i] += weights_t[j, i] * xj
        for i in range(m):
            out[b, i] += bias[i]
    return out


@jit
def tanh_rows(x):
    out = np.empty_like(x)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            out[b, i] = math.tanh(x[b, i])  # the C library's tanh, not a vectorised one
    return out


def _layers(module: Any) -> list[Layer]:
    """The layers of a torch module made of ``Sequential``, ``Linear``, ``ReLU``, ``Tanh``,
    ``Hardtanh``, ``Flatten`` and ``Identity``; ValueError naming any other."""
    from torch import nn

    if isinstance(module, nn.Sequential):
        return [layer for child in module for layer in _layers(child)]
    if isinstance(module, nn.Linear):
        weights = module.weight.detach().cpu().numpy().astype(np.float64)
        if module.bias is None:
            bias = np.zeros(weights.shape[0])
        else:
            bias = module.bias.detach().cpu().numpy().astype(np.float64)
        return [("linear", np.ascontiguousarray(weights.T), bias)]
    if isinstance(module, nn.ReLU):
        return [("relu",)]
    if isinstance(module, nn.Tanh):
        return [("tanh",)]
    if isinstance(module, nn.Hardtanh):
        return [("clip", float(module.min_val), float(module.max_val))]
    if isinstance(module, (nn.Flatten, nn.Identity)):
        return []
    raise ValueError(f"no deterministic evaluation for the layer {module!r}")


@dataclass(frozen=True)
class DeterministicActor:
    """The deterministic action of an SB3 actor: ``layers`` applied to the float32 observation
    in float64, then ``"clip"`` to [low, high] (PPO's Gaussian mean) or ``"squash"`` (SAC's
    tanh-squashed mean and TD3's tanh output, mapped from [-1, 1] onto [low, high])."""

    layers: tuple[Layer, ...]
    output: str
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def from_model(cls, model: Any) -> DeterministicActor:
        """The actor of a PPO, SAC or TD3 model with an MLP policy (weights copied now)."""
        from stable_baselines3 import PPO, SAC, TD3

        policy = model.policy
        if isinstance(model, PPO):
            layers = _layers(policy.mlp_extractor.policy_net) + _layers(policy.action_net)
            output = "squash" if policy.squash_output else "clip"
        elif isinstance(model, SAC):
            layers = _layers(model.actor.latent_pi) + _layers(model.actor.mu) + [("tanh",)]
            output = "squash"
        elif isinstance(model, TD3):
            layers = _layers(model.actor.mu)
            output = "squash"
        else:
            raise ValueError(f"no deterministic evaluation for {type(model).__name__} models")
        space = model.action_space
        return cls(
            tuple(layers),
            output,
            np.asarray(space.low, dtype=np.float64),
            np.asarray(space.high, dtype=np.float64),
        )

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (float64) of one observation (n_obs,), or the actions (B, k) of a batch
        (B, n_obs), row by row the same; each observation is first rounded to float32 as SB3
        rounds it."""
        single = np.ndim(observation) == 1
        x = np.atleast_2d(np.asarray(observation, dtype=np.float32)).astype(np.float64)
        for layer in self.layers:
            kind = layer[0]
            if kind == "linear":
                x = dense(layer[1], layer[2], x)
            elif kind == "relu":
                x = np.maximum(x, 0.0)
            elif kind == "tanh":
                x = tanh_rows(x)
            else:
                x = np.clip(x, layer[1], layer[2])
        if self.output == "squash":
            x = self.low + 0.5 * (x + 1.0) * (self.high - self.low)
        else:
            x = np.clip(x, self.low, self.high)
        return x[0] if single else x
