"""The files of a training run (``python -m tune rl train``), each written atomically:
``model.zip`` (SB3's), ``policy.json`` (the settings, the observation normalisation statistics,
the observation features and the action map, :mod:`tune.rl.policy`), ``train.csv`` (one row per
training episode, :data:`LOG_COLUMNS`), ``train.png`` and, when checkpoints
were chosen on the validation variants, ``validation.csv`` (one row per evaluation,
:data:`VALIDATION_COLUMNS`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wmr_gym.atomic import write_atomic_with

from ..files.writers import write_csv, write_text
from ..report.figures import new_figure, save_figure
from .policy import POLICY_FILE, policy_text

LOG_COLUMNS = (
    "timesteps",
    "episode",
    "return",
    "length",
    "final_position_error",
    "itae_position",
    "diverged",
)
VALIDATION_COLUMNS = (
    "timesteps",
    "median_itae_position",
    "median_final_position_error",
    "diverged",
    "best",
    "seconds",
)
OUTPUTS = ("model.zip", "policy.json", "train.csv", "train.png")
VALIDATION_FILE = "validation.csv"  # with checkpoint selection only


def write_outputs(out: Path, result) -> None:
    """The four outputs; earlier ones of the folder are removed first, so that none of another
    run stays beside them."""
    text = policy_text(result.policy_doc)  # checked before anything is written
    for name in (*OUTPUTS, VALIDATION_FILE):
        (out / name).unlink(missing_ok=True)
    write_csv(out / "train.csv", LOG_COLUMNS, result.rows)
    if result.validation_rows:
        write_csv(out / VALIDATION_FILE, VALIDATION_COLUMNS, result.validation_rows)
    plot_training(out / "train.png", result.rows, result.policy_doc)
    write_text(out / POLICY_FILE, text)
    write_atomic_with(out / "model.zip", lambda tmp: result.model.save(tmp))


def plot_training(path: Path, rows: list[tuple], doc: dict) -> None:
    """Return, final position error and ITAE of every training episode against timesteps, with
    the running median of 25 episodes."""
    fig, axes = new_figure((13, 3.8), ncols=3)
    data = np.array(rows, dtype=float).reshape(-1, 7)
    steps = data[:, 0]
    for ax, column, label, log in (
        (axes[0], 2, "episode return (training reward)", False),
        (axes[1], 4, "final position error [m]", True),
        (axes[2], 5, "ITAE position [m s^2]", True),
    ):
        values = data[:, column]
        ax.plot(steps, values, ".", ms=2, alpha=0.3, color="C0")
        if len(values) >= 25:
            med = np.array([np.median(values[max(0, i - 24) : i + 1]) for i in range(len(values))])
            ax.plot(steps, med, color="C1", lw=1.5, label="median of 25")
            ax.legend(fontsize=8)
        if log and np.all(values > 0):
            ax.set_yscale("log")
        ax.set_xlabel("timesteps")
        ax.set_title(label, fontsize=10)
    fig.suptitle(
        f"{doc['algo']} on {doc['env']} mode ({doc['controller']}), {doc['scenario_set']} "
        f"training split, seed {doc['seed']}, {doc['wall_time_s']:.0f} s",
        fontsize=10,
    )
    fig.tight_layout()
    save_figure(fig, path)
