"""simulate() for one robot with its trajectory, rollout() for a batch of gain vectors."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernel
from .atomic import write_atomic_text
from .controllers import Gains, gains_class
from .metrics import compute_metrics, metrics_to_dict
from .params import RobotParams
from .references import REFERENCE_STATE_NAMES, Reference, reference_rows
from .scenarios import Scenario, get_scenario
from .validation import horizon_steps, one_of, sampling, validate_torque_limit

# A kept trajectory takes 8 bytes per column and sample (about 110 B per step).
MAX_TRAJECTORY_BYTES = 4 * 2**30
# The reference columns a trajectory file adds after the kernel's.
REFERENCE_CSV_COLUMNS = REFERENCE_STATE_NAMES[:5]
# The paper's per-wheel saturation (sec. 6.1), PAPER_TORQUE_LIMIT [N m], is the one default of the
# envs, the commands and Controller. The library's simulate and rollout default to none, the
# paper's unsaturated figures.


def controller_kind(controller: str) -> int:
    """The kernel's kind of a controller name (``"torque"`` for external wheel torques)."""
    return kernel.CONTROLLER_KINDS[one_of("controller", controller, tuple(kernel.CONTROLLER_KINDS))]


def resolve_gains(controller: str, gains: Any) -> Gains:
    """A Gains record from a record, a ``{name: value}`` dict, an array or ``"paper"``."""
    cls = gains_class(controller)
    if isinstance(gains, str):
        if gains == "paper":
            return cls.paper()
        raise ValueError(f"unknown gains {gains!r}; pass 'paper', a dict, an array or a Gains")
    if isinstance(gains, Gains):
        if not isinstance(gains, cls):
            raise ValueError(
                f"{type(gains).__name__} given for controller {controller!r}; expected {cls.__name__}"
            )
        return gains
    if isinstance(gains, dict):
        return cls.from_dict(gains)
    return cls.from_array(gains)


def pad_gains(gains: np.ndarray) -> np.ndarray:
    """(P, k) gains to the kernel's (P, MAX_GAINS), finite-checked."""
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    if not np.all(np.isfinite(gains)):
        bad = np.argwhere(~np.isfinite(gains))[0]
        raise ValueError(f"gains must be finite; gains[{bad[0]}, {bad[1]}] = {gains[tuple(bad)]}")
    out = np.zeros((gains.shape[0], kernel.MAX_GAINS))
    out[:, : gains.shape[1]] = gains
    return out


@dataclass(frozen=True)
class Batch:
    """Kernel inputs for a list of (gains, scenario) pairs sharing dt and horizon: the members'
    record, their initial states (B, 5) and the shared horizon."""

    members: kernel.Members
    state0: np.ndarray
    horizon: kernel.Horizon
    imperfections: kernel.Imperfections | None = None

    @property
    def size(self) -> int:
        return self.state0.shape[0]

    @property
    def n_steps(self) -> int:
        return self.horizon.n_steps

    @property
    def dt(self) -> float:
        """The control (sample) period [s]."""
        return self.horizon.dt


def build_batch(
    scenarios: Sequence[Scenario],
    controller: str,
    gains: np.ndarray,
    *,
    torque_limit: float | None = None,
    dt: float = 1e-3,
    nominal: RobotParams | None = None,
    imperfect: bool = False,
    control_period: float | None = None,
) -> Batch:
    """Kernel inputs for member i = (gains[i], scenarios[i]); ``nominal`` is the controller's
    model of the robot (default: each scenario's plant as designed; the simulated plant is the
    one its realism options build, :meth:`~wmr_gym.realism.Realism.plant`). The controller
    samples every ``control_period`` [s] (default ``dt``) and the plant integrates in steps of
    ``dt`` [s] between samples."""
    ctrl = controller_kind(controller)
    if nominal is not None and not isinstance(nominal, RobotParams):
        raise TypeError(f"nominal must be a RobotParams or None, got {nominal!r}")
    period, substeps = sampling(dt, control_period)
    limit = validate_torque_limit(torque_limit)
    if not 1 <= len(scenarios) <= kernel.MAX_MEMBERS:
        raise ValueError(f"a batch has 1 to {kernel.MAX_MEMBERS} members, got {len(scenarios)}")
    durations = {s.duration for s in scenarios}
    if len(durations) != 1:
        raise ValueError(f"a batch needs one duration, got {sorted(durations)}")
    n_steps = horizon_steps(durations.pop(), period)
    g = pad_gains(gains)
    if g.shape[0] != len(scenarios):
        raise ValueError(f"{g.shape[0]} gain rows for {len(scenarios)} scenarios")
    plant = np.array([s.realism.plant(s.plant).coefficients() for s in scenarios])
    nom = (
        np.array([s.plant.coefficients() for s in scenarios])
        if nominal is None
        else np.tile(nominal.coefficients(), (len(scenarios), 1))
    )
    ref_kind, ref = reference_rows([s.reference for s in scenarios])
    members = kernel.Members(
        controller=ctrl,
        gains=g,
        plant=plant,
        nominal=nom,
        ref_kind=ref_kind,
        ref=ref,
        torque_limit=np.full(len(scenarios), limit),
    )
    imperfections = None
    if imperfect or any(s.realism.active for s in scenarios):
        imperfections = kernel.Imperfections(
            realism=np.array([s.realism.to_array() for s in scenarios]),
            noise_seed=np.array([s.realism.seed for s in scenarios], dtype=np.uint64),
        )
    return Batch(
        members=members,
        state0=np.array([s.initial_state() for s in scenarios]),
        horizon=kernel.Horizon(n_steps, period, substeps),
        imperfections=imperfections,
    )


@dataclass(frozen=True)
class Trajectory:
    """One closed-loop run. ``data`` has one row per sample t_k = k dt (``dt`` the control
    period [s]) in ``kernel.TRAJECTORY_COLUMNS`` order: the state at t_k and the torque applied
    over [t_k, t_k + dt), integrated in ``substeps`` RK4 steps. A diverged run stops at its
    last finite sample."""

    scenario: str
    controller: str
    gains: dict
    dt: float
    n_steps: int
    diverged: bool
    data: np.ndarray
    torque_limit: float | None = None
    substeps: int = 1
    reference: Reference | None = None

    columns = kernel.TRAJECTORY_COLUMNS
    reference_columns = REFERENCE_CSV_COLUMNS

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}") from None

    @property
    def duration(self) -> float:
        return self.n_steps * self.dt

    @property
    def metrics(self) -> dict:
        return compute_metrics(self)

    def reference_rows(self) -> np.ndarray:
        """(n, 5) reference at each row's time: ``REFERENCE_CSV_COLUMNS`` (x_r [m], y_r [m],
        theta_r [rad], v_r [m/s], omega_r [rad/s]); no columns without a reference."""
        if self.reference is None:
            return np.empty((self.data.shape[0], 0))
        return self.reference(self.data[:, kernel.COLUMN.t])[:, : len(REFERENCE_CSV_COLUMNS)]

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the rows, then the reference's columns, with a header line, atomically
        (temporary file, then rename)."""
        ref = self.reference_rows()
        header = [*self.columns, *(REFERENCE_CSV_COLUMNS if ref.shape[1] else ())]
        rows = np.hstack([self.data, ref])
        write_atomic_text(
            path,
            lambda f: np.savetxt(
                f, rows, delimiter=",", header=",".join(header), comments="", fmt="%.17g"
            ),
        )


def simulate(
    scenario: str | Scenario,
    controller: str,
    gains: Any = "paper",
    *,
    torque_limit: float | None = None,
    dt: float = 1e-3,
    nominal: RobotParams | None = None,
    torques: Any = None,
    control_period: float | None = None,
) -> Trajectory:
    """Run one closed loop over the scenario's horizon and keep its trajectory.

    Args:
        scenario: a scenario name (see ``wmr_gym.SCENARIOS``) or a Scenario.
        controller: ``"backstepping"`` or ``"pid"``, or ``"torque"`` to replay ``torques``
            open loop (:func:`replay_torques`; ``gains`` and ``nominal`` are then unused).
        gains: a Gains record of that controller, a ``{name: value}`` dict, an array in the
            record's field order, or ``"paper"``.
        torque_limit: per-wheel saturation [N m]; None for none.
        dt: integration step [s].
        nominal: the controller's model of the robot (default: the scenario's plant).
        torques: for ``"torque"``, (n, 2) wheel torques (tau_R, tau_L) [N m], row k held over
            one control period from t_k; the run lasts n periods instead of the scenario's
            duration.
        control_period: the controller's sample period [s], a whole number of ``dt`` (default
            ``dt``); the torques are held between samples and the trajectory has one row per
            sample. The horizon must be a whole number of periods.
    """
    if controller == "torque":
        return replay_torques(
            scenario, torques, torque_limit=torque_limit, dt=dt, control_period=control_period
        )
    if torques is not None:
        raise ValueError(f"torques are for controller 'torque', not {controller!r}")
    sc = get_scenario(scenario)
    record = resolve_gains(controller, gains)
    b = build_batch(
        [sc],
        controller,
        record.to_array()[None, :],
        torque_limit=torque_limit,
        dt=dt,
        nominal=nominal,
        control_period=control_period,
    )
    out = run_batch(b, trajectories=True)
    return Trajectory(
        scenario=sc.name,
        controller=controller,
        gains=record.to_dict(),
        dt=b.dt,
        n_steps=b.n_steps,
        diverged=bool(out.metrics[0, kernel.METRIC.diverged]),
        data=out.traj[0, : out.samples[0]],
        torque_limit=torque_limit,
        substeps=b.horizon.substeps,
        reference=sc.reference,
    )


def replay_torques(
    scenario: str | Scenario,
    torques: Any,
    *,
    torque_limit: float | None = None,
    dt: float = 1e-3,
    control_period: float | None = None,
) -> Trajectory:
    """Drive the scenario's robot open loop with a torque sequence and keep its trajectory.

    ``torques`` is (n, 2): row k's (tau_R, tau_L) [N m] is held over [k T, (k + 1) T), T the
    ``control_period`` [s] (default ``dt``), after saturation at ``torque_limit`` [N m per
    wheel, None for none]; the run has n periods from the scenario's initial state, whatever its
    duration, through the kernel's step (the same RK4, in steps of ``dt`` [s], and metrics as
    :func:`simulate`).
    """
    tau = np.asarray(torques, dtype=float) if torques is not None else np.empty((0, 0))
    if tau.ndim != 2 or tau.shape[1] != 2 or tau.shape[0] < 1:
        raise ValueError(
            f"torques must have shape (n, 2) with n >= 1 rows of (tau_R, tau_L), got "
            f"{np.shape(torques) if torques is not None else None}"
        )
    if not np.all(np.isfinite(tau)):
        k = int(np.argwhere(~np.isfinite(tau))[0, 0])
        raise ValueError(f"torques must be finite; row {k} is {tau[k].tolist()}")
    period, _ = sampling(dt, control_period)
    sc = get_scenario(scenario)
    sc = sc.with_options(duration=tau.shape[0] * period)
    b = build_batch(
        [sc],
        "torque",
        np.zeros((1, 1)),
        torque_limit=torque_limit,
        dt=dt,
        control_period=control_period,
    )
    out = _outputs(b, trajectories=True)
    kernel.replay_member(
        b.members, b.state0, b.horizon, np.ascontiguousarray(tau), out, b.imperfections
    )
    return Trajectory(
        scenario=sc.name,
        controller="torque",
        gains={},
        dt=b.dt,
        n_steps=b.n_steps,
        diverged=bool(out.metrics[0, kernel.METRIC.diverged]),
        data=out.traj[0, : out.samples[0]],
        torque_limit=torque_limit,
        substeps=b.horizon.substeps,
        reference=sc.reference,
    )


def _outputs(batch: Batch, *, trajectories: bool) -> kernel.RolloutOutput:
    rows = batch.n_steps + 1 if trajectories else 0
    need = batch.size * rows * kernel.N_COLUMNS * 8
    if need > MAX_TRAJECTORY_BYTES:
        raise ValueError(
            f"keeping {batch.size} trajectories of {rows} samples needs {need / 2**30:.1f} GiB; at "
            f"most {MAX_TRAJECTORY_BYTES / 2**30:.0f} GiB (use rollout for metrics only, or a "
            "larger dt or a shorter duration)"
        )
    return kernel.RolloutOutput(
        metrics=np.empty((batch.size, kernel.N_METRICS)),
        samples=np.zeros(batch.size, dtype=np.int64),
        traj=np.empty((batch.size if trajectories else 0, rows, kernel.N_COLUMNS)),
    )


def run_batch(batch: Batch, *, trajectories: bool = False) -> kernel.RolloutOutput:
    """Every member of ``batch`` over the whole horizon: metrics (B, N_METRICS), rows processed
    and, if ``trajectories``, the rows (B, n_steps + 1, N_COLUMNS). A single member runs on one
    thread (no thread start-up), a batch threaded over members."""
    out = _outputs(batch, trajectories=trajectories)
    kernel.rollout_batch(batch.members, batch.state0, batch.horizon, out, batch.imperfections)
    return out


def rollout(
    scenario: str | Scenario,
    controller: str,
    gains: Any,
    *,
    torque_limit: float | None = None,
    dt: float = 1e-3,
    nominal: RobotParams | None = None,
    control_period: float | None = None,
) -> dict:
    """Metrics of a batch of gain vectors on one scenario, no trajectories kept.

    ``gains`` is (P, k) in the Gains record's field order (a single (k,) vector is one row).
    Returns ``{metric: (P,) array}``; ``diverged`` is a bool array.
    """
    return rollout_many(
        [scenario],
        controller,
        gains,
        torque_limit=torque_limit,
        dt=dt,
        nominal=nominal,
        control_period=control_period,
        _squeeze=True,
    )


def _real_gain_array(gains: Any) -> np.ndarray:
    """``gains`` as a float64 array if every entry is a real number; ValueError naming the first
    that is not. ``np.asarray(..., dtype=float)`` alone would parse strings ("1.5"), drop complex
    parts with a mere warning and take bools as 0 and 1."""
    try:
        array = np.asarray(gains)
    except ValueError as exc:  # ragged rows
        raise ValueError(f"gains must be a (P, k) array of real numbers: {exc}") from None
    if array.dtype.kind not in "iuf":
        # As objects the entries keep their own types (a float beside a string stays a float), so
        # the one named is the first bad entry, not the first of an array numpy made all strings.
        entries = np.asarray(gains, dtype=object).reshape(-1)
        bad = next((i for i, v in enumerate(entries) if not _is_real(v)), None)
        if bad is not None:
            index = np.unravel_index(bad, array.shape)
            where = f"gains[{', '.join(str(int(i)) for i in index)}]" if index else "gains"
            raise ValueError(f"{where} must be a real number, got {entries[bad]!r}")
    try:
        return array.astype(float)
    except OverflowError:  # a Python int beyond a float's range
        raise ValueError("gains must be real numbers within a float's range") from None


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


@dataclass(frozen=True)
class RolloutRequest:
    """One :func:`rollout_many` call's arguments, for :func:`rollout_requests`."""

    scenarios: Sequence[str | Scenario]
    controller: str
    gains: Any
    torque_limit: float | None = None
    dt: float = 1e-3
    nominal: RobotParams | None = None
    control_period: float | None = None


def rollout_many(
    scenarios: Sequence[str | Scenario],
    controller: str,
    gains: Any,
    *,
    torque_limit: float | None = None,
    dt: float = 1e-3,
    nominal: RobotParams | None = None,
    control_period: float | None = None,
    _squeeze: bool = False,
) -> dict:
    """Metrics of every (gain vector, scenario) pair in one batched kernel call.

    Returns ``{metric: (P, S) array}`` for P gain rows and S scenarios (``(P,)`` from
    :func:`rollout`). Scenarios of different durations are run in one call per duration;
    ``dt`` and ``control_period`` [s] as in :func:`simulate`.
    """
    request = RolloutRequest(
        tuple(scenarios), controller, gains, torque_limit, dt, nominal, control_period
    )
    metrics = rollout_requests([request])[0]
    if _squeeze:
        metrics = {k: v[:, 0] for k, v in metrics.items()}
    return metrics


def rollout_requests(requests: Sequence[RolloutRequest]) -> list[dict]:
    """:func:`rollout_many` of each request, the members of all of them that can share a kernel
    call (the same controller, timing, horizon and build, ideal or realistic) in one call: many
    small searches advance in lockstep as one batch, which keeps the kernel's threads busy. Each
    member is integrated on its own, so every figure is the one of a separate call, to the bit."""
    plans = [_plan(r) for r in requests]
    outs = [np.empty((g.shape[0], len(resolved), kernel.N_METRICS)) for g, resolved, _ in plans]
    calls: dict[tuple, list[tuple[int, list[int], Batch]]] = {}
    for i, (g, resolved, r) in enumerate(plans):
        P = g.shape[0]
        for duration in sorted({s.duration for s in resolved}):
            cols = [j for j, s in enumerate(resolved) if s.duration == duration]
            b = build_batch(
                [resolved[j] for _ in range(P) for j in cols],
                r.controller,
                np.repeat(g, len(cols), axis=0),
                torque_limit=r.torque_limit,
                dt=r.dt,
                nominal=r.nominal,
                control_period=r.control_period,
            )
            key = (r.controller, b.horizon, b.imperfections is None)
            calls.setdefault(key, []).append((i, cols, b))
    for parts in calls.values():
        for group in _within_cap(parts):
            metrics = run_batch(_merged([b for _, _, b in group])).metrics
            start = 0
            for i, cols, b in group:
                block = metrics[start : start + b.size]
                outs[i][:, cols, :] = block.reshape(-1, len(cols), kernel.N_METRICS)
                start += b.size
    return [metrics_to_dict(out) for out in outs]


def _plan(r: RolloutRequest) -> tuple[np.ndarray, list[Scenario], RolloutRequest]:
    """A request's gain rows and scenarios, checked as :func:`rollout_many` promises."""
    cls = gains_class(r.controller)
    g = np.atleast_2d(_real_gain_array(r.gains))
    if g.ndim != 2 or g.shape[1] != len(cls.names()):
        raise ValueError(
            f"{r.controller} gains must have shape (P, {len(cls.names())}) in the order "
            f"{cls.names()}, got {np.shape(r.gains)}"
        )
    if g.shape[0] == 0:
        raise ValueError(f"{r.controller} gains must have at least one row, got shape {g.shape}")
    if g.shape[0] * len(r.scenarios) > kernel.MAX_MEMBERS:
        raise ValueError(
            f"{g.shape[0]} gain rows x {len(r.scenarios)} scenarios is more than the "
            f"{kernel.MAX_MEMBERS} members a batch may have"
        )
    resolved = [get_scenario(s) for s in r.scenarios]
    if not resolved:
        raise ValueError("at least one scenario is needed")
    return g, resolved, r


def _within_cap(parts: list) -> list[list]:
    """``parts`` (each ``(request, columns, batch)``) in consecutive groups of at most
    ``kernel.MAX_MEMBERS`` members."""
    groups: list[list] = [[]]
    size = 0
    for part in parts:
        if groups[-1] and size + part[2].size > kernel.MAX_MEMBERS:
            groups.append([])
            size = 0
        groups[-1].append(part)
        size += part[2].size
    return groups


def _merged(batches: list[Batch]) -> Batch:
    """One batch of the members of ``batches`` (which share their controller, horizon and
    build), in order."""
    if len(batches) == 1:
        return batches[0]
    first = batches[0]
    members = kernel.Members(
        first.members.controller,
        *(
            np.concatenate([getattr(b.members, f) for b in batches])
            for f in kernel.Members._fields[1:]
        ),
    )
    imperfections = None
    if first.imperfections is not None:
        imperfections = kernel.Imperfections(
            *(
                np.concatenate([getattr(b.imperfections, f) for b in batches])
                for f in kernel.Imperfections._fields
            )
        )
    return Batch(
        members=members,
        state0=np.concatenate([b.state0 for b in batches]),
        horizon=first.horizon,
        imperfections=imperfections,
    )
