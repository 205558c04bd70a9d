"""The callbacks of a training run (imports stable-baselines3): the episode log and progress bar
(:class:`TrainLog`) and checkpoint selection on validation variants (:class:`BestOnValidation`).
"""

from __future__ import annotations

import copy
import sys
import time
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize
from tqdm import tqdm

from wmr_gym.policies import run_policies
from wmr_gym.scenarios import Scenario

from .features import features_from_dict
from .policy import ObsNormalization, SB3Policy

VALIDATION_METRICS = ("itae_position", "final_position_error")  # selection: their medians


class TrainLog(BaseCallback):
    """Every ended episode as a row of :data:`LOG_COLUMNS` (the return is the training reward's,
    before normalisation; the metrics are the kernel's), and a tqdm progress bar on stderr."""

    def __init__(self, total: int, progress: bool):
        super().__init__()
        self.rows: list[tuple] = []
        self.total = total
        self.progress = progress
        self._bar: tqdm | None = None

    def _on_training_start(self) -> None:
        if self.progress:
            self._bar = tqdm(total=self.total, unit="step", file=sys.stderr, smoothing=0.1)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is None:
                continue
            m = info["metrics"]  # an episode ends at the horizon or by divergence: metrics given
            self.rows.append(
                (
                    int(self.num_timesteps),
                    len(self.rows) + 1,
                    float(episode["r"]),
                    int(episode["l"]),
                    float(m["final_position_error"]),
                    float(m["itae_position"]),
                    int(m["diverged"]),
                )
            )
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
            recent = self.rows[-50:]
            if recent:
                error = float(np.median([r[4] for r in recent]))
                self._bar.set_postfix(final_error=f"{error:.3g} m", refresh=False)
        return True

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def normalization_of(normalized: VecNormalize) -> ObsNormalization:
    """A copy of ``VecNormalize``'s observation map as it stands."""
    rms = normalized.obs_rms
    return ObsNormalization(
        rms.mean.astype(np.float64),
        rms.var.astype(np.float64),
        normalized.clip_obs,
        normalized.epsilon,
    )


def validation_score(policy: SB3Policy, controller: str, eval_kwargs: dict, variants: list):
    """(median ITAE of position [m s^2], median final position error [m], diverged count) of
    ``policy`` over ``variants``, run as one batch by the one evaluation path."""
    runs = [run.metrics for run in run_policies(policy, variants, controller, **eval_kwargs)]
    return (
        float(np.median([m["itae_position"] for m in runs])),
        float(np.median([m["final_position_error"] for m in runs])),
        int(sum(m["diverged"] for m in runs)),
    )


class BestOnValidation(BaseCallback):
    """Every ``every`` steps, and before the first, scores the deterministic policy (with the
    observation features, the normalisation of that moment and the action map) on the
    validation ``variants`` and keeps a copy of the policy's parameters and normalisation at the
    lowest median of ``metric`` (``"itae_position"`` or ``"final_position_error"``; a diverged
    run counts first: fewer divergences always win). ``rows`` holds one
    :data:`~tune.rl.outputs.VALIDATION_COLUMNS` row per evaluation (``seconds``: the wall time from the start of
    training to the end of that evaluation)."""

    def __init__(
        self,
        every: int,
        variants: list[Scenario],
        controller: str,
        eval_kwargs: dict,
        normalized: VecNormalize,
        action_map: Any,
        metric: str = "itae_position",
        features: dict[str, Any] | None = None,
    ):
        super().__init__()
        if metric not in VALIDATION_METRICS:
            raise ValueError(f"metric must be one of {VALIDATION_METRICS}, got {metric!r}")
        self.metric = metric
        self.features = features
        self.every = every
        self.variants = variants
        self.controller = controller
        self.eval_kwargs = eval_kwargs
        self.normalized = normalized
        self.action_map = action_map
        self.rows: list[tuple] = []
        self.best: tuple[tuple[int, float], int, dict, ObsNormalization] | None = None
        self._next = 0

    def _evaluate(self) -> None:
        norm = normalization_of(self.normalized)
        policy = SB3Policy(self.model, norm, self.action_map, features_from_dict(self.features))
        itae, error, diverged = validation_score(
            policy, self.controller, self.eval_kwargs, self.variants
        )
        key = (diverged, itae if self.metric == "itae_position" else error)
        better = self.best is None or key < self.best[0]
        if better:
            state = copy.deepcopy(self.model.policy.state_dict())
            self.best = (key, int(self.num_timesteps), state, norm)
        seconds = time.perf_counter() - self._start
        self.rows.append((int(self.num_timesteps), itae, error, diverged, int(better), seconds))
        self._next = self.num_timesteps + self.every

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._evaluate()  # the initial policy competes too

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._evaluate()
        return True

    def restore_best(self) -> tuple[int, ObsNormalization]:
        """Load the best parameters into the model; returns their timesteps and normalisation."""
        _, timesteps, state, norm = self.best
        self.model.policy.load_state_dict(state)
        return timesteps, norm
