"""Nonlinear model predictive control of the robot's wheel torques (needs CasADi:
``pip install "wmr-gym[bounds]"``).

Every control period :class:`NMPC` solves a finite-horizon optimal control problem on the
nominal model (the scenario's ``plant``: eq. 9 with the posture kinematics of eq. 5, the
model the controllers are designed on) and applies the first torques of the solution, held over
the period. The problem, by direct multiple shooting over N = horizon / period intervals:

- states x_0..x_N (x, y, theta, v, omega) and torques u_0..u_{N-1} (tau_R, tau_L), x_0 the
  measured state, each interval's torques held over it, continuity x_{k+1} = F(x_k, u_k) by
  RK4 sub-steps of at most :data:`MAX_SUBSTEP` (the kernel's RK4 and rate functions,
  :mod:`wmr_gym.casadi_model`);
- the tuner's cost (:class:`~wmr_gym.cost.CostWeights`) over the horizon, in a form a Newton
  solver can take: node k (k >= 1, at absolute time t_k, the episode's own clock) adds
  h t_k (w_p P_k + w_h Q_k) with slack variables P_k >= |e|_k and Q_k >= |e3_k| (equal at the
  optimum), the ITAE rule of the kernel; interval k adds w_e h (tau_R^2 + tau_L^2), the energy
  term. |e| <= P is the bounds' polygon (:func:`~wmr_gym.casadi_model.polygon_slack`, 16 sides:
  P >= 0.981 |e|), linear and regular where the plan keeps |e| at 0, and |e3| <= Q is
  Q >= +/- atan2(sin e3, cos e3);
- the torque limit |tau| <= torque_limit as bounds on every u_k (hard constraints).

The previous solution shifted by one period (its last interval repeated), with its
multipliers, starts each solve (``warm_start=True``); IPOPT keeps its iterates inside the
torque bounds, so even an unconverged solve returns admissible torques (such solves are counted
in :attr:`NMPC.failures`).

The controller is a predictor of the torque-mode env (SB3's ``predict``), so
:func:`wmr_gym.policies.run_policy` runs it on the kernel's plant like every other policy: it
sees the env's observation only (the measured errors, speeds and reference speeds), counts the
decisions of each member to know its clock, and rebuilds the measured pose from the errors and
the reference at that time. On a scenario with realism it still predicts with the nominal model
(``scenario.plant``), never with the variant's true parameters.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .casadi_model import (
    frame_error_function,
    frame_rows,
    heading_slack,
    load_casadi,
    polygon_slack,
    rk4_step,
)
from .catalog import MPC_HORIZON, MPC_PERIOD, PAPER_TORQUE_LIMIT
from .cost import CostWeights, weighted_cost
from .envs.observation_names import OBS
from .scenarios import Scenario, get_scenario
from .validation import horizon_intervals, positive

DEFAULT_PERIOD = MPC_PERIOD  # s
DEFAULT_HORIZON = MPC_HORIZON  # s
# The prediction's RK4 sub-steps are at most this long [s]: RK4 of eq. (9) at the speeds the
# limited robot reaches on paper-offset (several m/s, where the yaw rate's coupling to v is
# stiff) needs steps of a few milliseconds to stay stable.
MAX_SUBSTEP = 0.005
# IPOPT: a tolerance on the objective scaled by the horizon's weights (_Problem), and a warm
# start that trusts the shifted solution.
IPOPT_OPTIONS = {
    "tol": 1e-9,
    "acceptable_tol": 1e-6,
    "acceptable_iter": 3,
    "max_iter": 100,
    "print_level": 0,
    "sb": "yes",
    "bound_relax_factor": 0.0,  # the torque limit exactly, not relaxed by IPOPT's 1e-8
}
WARM_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_init": 1e-6,
}


@dataclass(frozen=True)
class SolveStats:
    """The solves of a run: ``seconds`` [s] and ``iterations`` of each, and how many did not
    converge (``failures``: IPOPT's iterate was used, within the torque limit)."""

    seconds: np.ndarray
    iterations: np.ndarray
    failures: int

    def summary(self) -> dict:
        """Median, 99th percentile and largest solve time [ms], mean iterations, the number of
        solves and of failures (finite numbers; zeros where nothing was solved)."""
        if self.seconds.size == 0:
            return {"solves": 0, "median_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0,
                    "mean_iterations": 0.0, "failures": 0}  # fmt: skip
        ms = 1e3 * self.seconds
        return {
            "solves": int(ms.size),
            "median_ms": float(np.median(ms)),
            "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max()),
            "mean_iterations": float(np.mean(self.iterations)),
            "failures": int(self.failures),
        }


def _nlpsol(ca, name: str, nlp: dict, warm: bool):
    """IPOPT on ``nlp``, with or without the warm-start options."""
    options = {**IPOPT_OPTIONS, **(WARM_OPTIONS if warm else {})}
    return ca.nlpsol(
        name, "ipopt", nlp, {"expand": True, "print_time": False, "error_on_fail": False,
                             "show_eval_warnings": False,
                             "ipopt": options}
    )  # fmt: skip


class _Problem:
    """The NLP of one nominal model and one horizon, built once. Parameters: x_0 (5), the
    reference frame rows (4, N) at nodes 1..N, the nodes' ITAE weights h t_k (N,). Variables,
    node by node (a banded KKT system): (x_k, u_k, P_k, Q_k) for k < N, then (x_N, P_N, Q_N),
    with the slacks P_k >= |e|_k and Q_k >= |e3_k| (equal at the optimum; node 0's unused)."""

    def __init__(self, ca, coef: list[float], n: int, h: float, limit: float, w: CostWeights):
        substeps = max(1, math.ceil(h / MAX_SUBSTEP - 1e-9))
        f = rk4_step(ca, coef)
        xs, us = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
        x = xs
        for _ in range(substeps):
            x = f(x, us, h / substeps)
        interval = ca.Function("interval", [xs, us], [x]).map(n)
        err = frame_error_function(ca).map(n)
        V = ca.SX.sym("V", 9 * n + 7)
        cols = ca.reshape(V[: 9 * n], 9, n)
        X = ca.horzcat(cols[:5, :], V[9 * n : 9 * n + 5])
        U = cols[5:7, :]
        P = ca.horzcat(cols[7, :], V[9 * n + 5])[:, 1:]
        Q = ca.horzcat(cols[8, :], V[9 * n + 6])[:, 1:]
        x0 = ca.SX.sym("x0", 5)
        ref = ca.SX.sym("ref", 4, n)
        tw = ca.SX.sym("tw", 1, n)
        E = err(X[:, 1:], ref)
        J = weighted_cost(
            w.position, w.heading, w.energy, ca.mtimes(P, tw.T), ca.mtimes(Q, tw.T),
            h * ca.sumsqr(U),
        )  # fmt: skip
        g = ca.vertcat(
            X[:, 0] - x0,
            ca.vec(X[:, 1:] - interval(X[:, :-1], U)),
            *polygon_slack(ca, P, E[0, :], E[1, :]),  # P >= 0.981 |e|: casadi_model.NORM_SIDES
            # Q >= +/- atan2 always: the form for a robot turning round (cos Q <= cos e3, which
            # the bounds take) left 45 of 50 solves at the iteration limit on paper-offset's
            # first second, against 18 of 100 with atan2 (measured)
            *heading_slack(ca, E, Q, turns=False),
        )
        self.n, self.h, self.substeps = n, h, substeps
        n_eq = 5 * (n + 1)
        self.lbg = np.zeros(g.shape[0])
        self.ubg = np.concatenate([np.zeros(n_eq), np.full(g.shape[0] - n_eq, np.inf)])
        lb = np.full((9, n), -np.inf)
        lb[5:7] = -limit
        lb[7:] = 0.0
        ub = -lb
        ub[7:] = np.inf
        lb[7:, 0] = ub[7:, 0] = 0.0  # node 0's slacks carry no weight
        self.lbw = np.concatenate([lb.ravel("F"), [-np.inf] * 5, [0.0, 0.0]])
        self.ubw = np.concatenate([ub.ravel("F"), [np.inf] * 7])
        self.slacks = ca.Function("slacks", [V, ref], [ca.sqrt(E[0, :] ** 2 + E[1, :] ** 2),
                                                       ca.fabs(ca.atan2(E[3, :], E[2, :]))])  # fmt: skip
        # the objective over the sum of the ITAE weights: a mean error [m or rad] plus the
        # energy's share, of order 1e-3 to 1, so that IPOPT's tolerance is about a micrometre
        # whatever the time (the raw cost grows from near 0 at t = 0 as t^2)
        nlp = {"x": V, "f": J / ca.sum2(tw), "g": g, "p": ca.vertcat(x0, ca.vec(ref), tw.T)}
        self.cold = _nlpsol(ca, "nmpc", nlp, warm=False)
        self.warm = _nlpsol(ca, "nmpc_warm", nlp, warm=True)

    def pack(self, states: np.ndarray, torques: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """The decision vector of (n+1, 5) states and (n, 2) torques, with the slacks at the
        errors of the states against the (4, n) reference frame rows (just above them)."""
        v = np.zeros(9 * self.n + 7)
        cols = v[: 9 * self.n].reshape(self.n, 9)
        cols[:, :5] = states[:-1]
        cols[:, 5:7] = torques
        v[9 * self.n : 9 * self.n + 5] = states[-1]
        p, q = (np.asarray(a).ravel() * 1.0001 + 1e-9 for a in self.slacks(v, ref))
        cols[1:, 7], cols[1:, 8] = p[:-1], q[:-1]
        v[9 * self.n + 5 :] = p[-1], q[-1]
        return v

    def shift(self, v: np.ndarray) -> np.ndarray:
        """A decision vector (or its bound multipliers) one period on: node k + 1's entries at
        node k (the same absolute time), the last node's kept and its torques repeated. (The
        model's step from the last node instead made no difference to the iterations on
        circle, and from a wild plan on paper-offset it stepped to non-finite states.)"""
        out = v.copy()
        n = self.n
        out[: 9 * (n - 1)] = v[9 : 9 * n]
        last = out[9 * (n - 1) : 9 * n]
        last[:5], last[7:] = v[9 * n : 9 * n + 5], v[9 * n + 5 :]
        out[7:9] = 0.0  # node 0's slacks are fixed at 0
        return out

    def shift_g(self, lam: np.ndarray) -> np.ndarray:
        """Constraint multipliers one period on: each block of per-node constraints moved one
        node back, the last one's repeated."""
        out = lam.copy()
        n = self.n
        gaps = out[5 : 5 * (n + 1)]
        gaps[:-5] = lam[10 : 5 * (n + 1)]
        rest = out[5 * (n + 1) :].reshape(-1, n)
        rest[:, :-1] = lam[5 * (n + 1) :].reshape(-1, n)[:, 1:]
        return out

    def unpack(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (n+1, 5) states and (n, 2) torques of a decision vector."""
        cols = v[: 9 * self.n].reshape(self.n, 9)
        states = np.vstack([cols[:, :5], v[9 * self.n : 9 * self.n + 5][None, :]])
        return states, cols[:, 5:7].copy()


@dataclass
class _Member:
    """One batch member's clock (its decision count) and its last solution (the warm start)."""

    decision: int = 0
    problem: _Problem | None = None
    w: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None


class NMPC:
    """Nonlinear MPC of the wheel torques as a torque-mode predictor (module docstring).

    Args:
        scenarios: the scenario of each batch member, in the order of the observation rows
            (one scenario, or one per row; a name or a :class:`~wmr_gym.scenarios.Scenario`).
            Each is predicted with its ``plant`` and tracked along its ``reference``.
        torque_limit: per-wheel torque limit [N m], finite: the hard constraint, and the scale
            of the env's action (give the env the same limit).
        period: control period [s] (the env's ``control_period``).
        horizon: prediction horizon [s], a whole number of periods.
        weights: the cost's weights (default the tuner's).
        warm_start: start each solve from the previous one shifted (True) or from holding the
            measured state with zero torques (False).

    ValueError for a period that is not positive, a horizon shorter than the period or not a
    whole number of periods, or a limit that is not positive and finite; ImportError without
    CasADi.
    """

    def __init__(
        self,
        scenarios: str | Scenario | Sequence[str | Scenario],
        *,
        torque_limit: float = PAPER_TORQUE_LIMIT,
        period: float = DEFAULT_PERIOD,
        horizon: float = DEFAULT_HORIZON,
        weights: CostWeights | None = None,
        warm_start: bool = True,
    ):
        period = positive("period", period, "s")
        horizon = positive("horizon", horizon, "s")
        n = horizon_intervals(horizon, period)
        if torque_limit is None:
            raise ValueError("torque_limit must be finite and > 0 [N m], got None")
        limit = positive("torque_limit", torque_limit, "N m")
        if isinstance(scenarios, (str, Scenario)):
            scenarios = [scenarios]
        self.scenarios = [get_scenario(s) for s in scenarios]
        if not self.scenarios:
            raise ValueError("NMPC needs at least one scenario")
        self.period, self.horizon, self.n = period, horizon, n
        self.torque_limit = limit
        self.weights = CostWeights() if weights is None else weights
        self.warm_start = bool(warm_start)
        self._ca = load_casadi("wmr_gym.mpc.NMPC")
        self._problems: dict[tuple, _Problem] = {}
        self._members: list[_Member] = []
        self._seconds: list[float] = []
        self._iterations: list[int] = []
        self.failures = 0

    # -------------------------------------------------------------- the problem
    def problem(self, scenario: Scenario) -> _Problem:
        """The NLP of ``scenario``'s nominal model (built once per model)."""
        key = tuple(scenario.plant.coefficients().tolist())
        if key not in self._problems:
            self._problems[key] = _Problem(
                self._ca, list(key), self.n, self.period, self.torque_limit, self.weights
            )
        return self._problems[key]

    def nodes(self, scenario: Scenario, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The plan's nodes 1..N from time ``t`` [s]: their times (N,) [s] and the reference
        frame rows (4, N) there."""
        times = t + self.period * np.arange(1, self.n + 1)
        return times, frame_rows(np.atleast_2d(scenario.reference(times)))

    def solve(
        self, scenario: Scenario, t: float, state: np.ndarray, member: _Member | None = None
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """One solve from ``state`` (x, y, theta, v, omega) at time ``t``: the planned (n+1, 5)
        states, (n, 2) torques [N m] and CasADi's stats (``iter_count``, ``success``,
        ``return_status``). With ``member`` its last solution, shifted, is the warm start and
        this solution replaces it."""
        state = np.array(state, dtype=float)
        prob = self.problem(scenario)
        warm = self.warm_start and member is not None and member.problem is prob
        if warm:
            # the heading on the plan's branch: a reference heading that wraps at +/- pi (as
            # circle's does every 12.6 s) would otherwise put the measured heading 2 pi away
            # from the plan's node 0, and the solves at every wrap stopped at the iteration
            # limit, their iterates spinning the robot round (e3 -2.5 rad on circle at 7 s)
            state[2] += 2 * math.pi * round((member.w[2] - state[2]) / (2 * math.pi))
        times, ref = self.nodes(scenario, t)
        p = np.concatenate([state, ref.ravel("F"), self.period * times])  # _Problem's order
        if warm:
            solver, args = prob.warm, {"x0": member.w, "lam_x0": member.lam_x,
                                       "lam_g0": member.lam_g}  # fmt: skip
        else:  # the measured state held with zero torques (multiple shooting allows it)
            start = prob.pack(np.tile(state, (self.n + 1, 1)), np.zeros((self.n, 2)), ref)
            solver, args = prob.cold, {"x0": start}
        begun = time.perf_counter()
        sol = solver(p=p, lbx=prob.lbw, ubx=prob.ubw, lbg=prob.lbg, ubg=prob.ubg, **args)
        self._seconds.append(time.perf_counter() - begun)
        stats = solver.stats()
        if stats.get("return_status") == "NonIpopt_Exception_Thrown":
            raise KeyboardInterrupt  # CasADi swallows Ctrl-C inside a solve and says this
        self._iterations.append(int(stats.get("iter_count", 0)))
        w = np.asarray(sol["x"]).ravel()
        lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        if not stats.get("success", False):
            self.failures += 1  # IPOPT's last iterate is used: inside the torque bounds
        if not np.all(np.isfinite(w)):  # never a non-finite torque: the start, and no warm
            w, lam_x, lam_g = args["x0"], None, None
        states, torques = prob.unpack(w)
        if member is not None:
            finite = lam_x is not None and all(np.all(np.isfinite(a)) for a in (w, lam_x, lam_g))
            member.problem = prob if finite else None  # a cold start next, where not finite
            member.w = prob.shift(w)
            member.lam_x = prob.shift(lam_x) if finite else None
            member.lam_g = prob.shift_g(lam_g) if finite else None
        return states, torques, stats

    # -------------------------------------------------------------- the predictor
    def measured_state(self, scenario: Scenario, t: float, row: np.ndarray) -> np.ndarray:
        """The measured (x, y, theta, v, omega) of an observation row at time ``t``: the pose
        from the robot-frame errors e = R(theta)^T (q_r - q) (eq. 10) and the reference at t.
        ValueError if the row's reference speeds are not the scenario's at t (the rows are not
        in the order of ``scenarios``, or the clock is wrong)."""
        ref = np.atleast_2d(scenario.reference(np.array([t])))[0]
        v_r, w_r = float(row[OBS.v_r]), float(row[OBS.omega_r])
        if not (
            math.isclose(v_r, ref[3], rel_tol=1e-5, abs_tol=1e-5)
            and math.isclose(w_r, ref[4], rel_tol=1e-5, abs_tol=1e-5)
        ):
            raise ValueError(
                f"the observation's reference speeds ({v_r:.6g} m/s, {w_r:.6g} rad/s) are not "
                f"{scenario.name}'s at t = {t:g} s ({ref[3]:.6g}, {ref[4]:.6g}): the rows must "
                "follow the order of the scenarios, each from its episode start"
            )
        e3 = math.atan2(float(row[OBS.sin_e3]), float(row[OBS.cos_e3]))
        th = ref[2] - e3
        e1, e2 = float(row[OBS.e1]), float(row[OBS.e2])
        c, s = math.cos(th), math.sin(th)
        x = ref[0] - (c * e1 - s * e2)
        y = ref[1] - (s * e1 + c * e2)
        return np.array([x, y, th, float(row[OBS.v]), float(row[OBS.omega])])

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The torque-mode action (tau_R, tau_L) / torque_limit of each observation row (SB3's
        convention; one row or a batch). A member's clock restarts where ``episode_start`` is
        set (and on the first call)."""
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        rows = obs[None, :] if single else obs
        n = rows.shape[0]
        if len(self.scenarios) not in (1, n):
            raise ValueError(
                f"{n} observation rows for {len(self.scenarios)} scenarios: give one scenario "
                "or one per row"
            )
        if len(self._members) != n:
            self._members = [_Member() for _ in range(n)]
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (n,))
            for i in np.flatnonzero(starts):
                self._members[i] = _Member()
        actions = np.empty((n, 2))
        for i in range(n):
            member = self._members[i]
            sc = self.scenarios[i if len(self.scenarios) > 1 else 0]
            t = member.decision * self.period
            x = self.measured_state(sc, t, rows[i])
            _, torques, _ = self.solve(sc, t, x, member)
            actions[i] = np.clip(torques[0] / self.torque_limit, -1.0, 1.0)
            member.decision += 1
        return (actions[0] if single else actions), state

    def stats(self) -> SolveStats:
        """The solve times, iterations and failures of every solve so far."""
        return SolveStats(
            np.asarray(self._seconds, float), np.asarray(self._iterations, int), self.failures
        )

    def env_kwargs(self) -> dict:
        """The torque-mode env's arguments this controller is for: its limit and period."""
        return {"torque_limit": self.torque_limit, "control_period": self.period}
