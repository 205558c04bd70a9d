"""Optimal open-loop bounds: the least settling time and the least tuning cost that any controller
could reach on a scenario under a per-wheel torque limit (needs CasADi: ``pip install
"wmr-gym[bounds]"``).

An open-loop torque sequence chosen knowing the whole future is at least as good as every causal
controller (fixed gains, scheduled or learned) on the same robot, limit and start, so the optimum
of each problem below bounds them all from below:

- :func:`minimum_time`: the least T at which the robot can be inside the tracking band
  (e_p <= 0.02 m and |e3| <= 0.02 rad, the tolerances of ``settling_time_tracking``), or, with
  ``exact=True``, exactly on the reference with its velocities (v_r, omega_r);
- :func:`minimum_cost`: the least tuning cost (:class:`~wmr_gym.cost.CostWeights`) over a window
  [0, T_w]; the integrands are non-negative, so it bounds the cost over any longer horizon.

Discretisation (direct multiple shooting): N intervals of length h, the torques held over each,
the state at every node a decision variable, and one classical RK4 step per interval as the
continuity constraint, written with the kernel's own rate functions (eq. 9 and the posture
kinematics, :mod:`wmr_gym.dynamics`) and the kernel's RK4 combination. The cost problem uses
h = dt / refine (the simulator's dt when ``refine`` = 1) and the kernel's sample rules: the
trapezoid rule over node errors for the ITAE terms and the held torques for the energy, so its
value is the kernel's cost of the same sequence. The time problems leave T free with h = T / N
<= dt. IPOPT (bundled with CasADi) solves each problem from a closed-loop run of tuned gains
(a cost problem of 1 s or more first on 4 ms intervals, whose optimum starts the 1 ms one; ``exact`` from a
least-cost replay); it returns a local optimum, which the replay through the kernel confirms as
achieved and the comparison with the project's controllers checks as a bound.

Every record carries a replay check: its torque sequence run through
:func:`wmr_gym.simulate` in torque mode (the compiled kernel, not CasADi), with the difference of
end states and of values.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .background import Background
from .casadi_model import frame_error_function, frame_rows, heading_slack, load_casadi, rk4_step
from .controllers import BacksteppingGains
from .controllers.kinematic import frame_error
from .cost import CostWeights, weighted_cost
from .kernel import COLUMN, STATE, TRACKING_TOLERANCE_HEADING, TRACKING_TOLERANCE_POSITION
from .scenarios import Scenario, get_scenario
from .simulation import Trajectory, replay_torques, simulate
from .validation import positive, validate_dt, validate_torque_limit, whole_steps

# The closed loop every initial guess comes from: backstepping gains tuned by the main job on
# paper-origin and paper-offset at 0.3 N m (results/latest/backstepping/best_gains.json). Only the
# starting point depends on it: IPOPT moves from there to a local optimum.
GUESS_CONTROLLER = "backstepping"
GUESS_GAINS = BacksteppingGains(k1=4.578, k2=299.6, k3=1.678, k4=15.36, k5=173.9)

BAND_MARGIN = 1e-6  # the band is tightened by this fraction so that the replay lands inside it
EXACT_TOLERANCE = 1e-3  # m, rad, m/s, rad/s: where a closed loop counts as on the reference
WINDOW_CHANGE = 0.01  # doubling the cost window may change the bound by at most this fraction
# A bound that grows by this factor when its window doubles has a cost rate that does not decay
# (on circle the optimum keeps e_p of about 3 mm, so its ITAE grows as T_w^2): the window then
# goes straight to the scenario's duration.
UNSETTLED = 2.0
# bound_relax_factor 0: IPOPT otherwise relaxes every inequality by 1e-8, which lets P fall
# below e_p by 1e-4 m through P^2 >= e1^2 + e2^2; METIS ordering (mumps_pivot_order 5) factors
# the banded KKT systems several times faster than MUMPS's automatic choice here. The adaptive
# barrier update converges on paper-offset (a robot turning round at 30 m/s), where the
# monotone one stalls near the optimum and falls into restoration. The objectives are scaled
# to about 1 by the guess's value, so tol is relative.
IPOPT_OPTIONS = {
    "tol": 1e-9,
    "acceptable_tol": 1e-8,
    "mu_strategy": "adaptive",
    "max_iter": 3000,
    "print_level": 0,
    "bound_relax_factor": 0.0,
    "mumps_pivot_order": 5,
    "sb": "yes",
}
# A refinement starts from a solution that is feasible on the finer grid: keep it where it is
# (IPOPT otherwise pushes bang-bang torques 1 % off their bounds and loses it).
WARM_OPTIONS = {"bound_push": 1e-9, "bound_frac": 1e-9, "mu_init": 1e-6}
# A cost problem at 1 ms is first solved on COARSEN times longer intervals (4 ms: RK4 still
# stable at the 30 m/s of paper-offset, where the yaw rate's v-coupling is about 500 1/s), whose
# optimum, subdivided, starts the 1 ms problem: several times fewer iterations on the fine grid
# than from the closed loop. Only the fine problem is the bound.
COARSEN = 4
# ... on windows of at least this many intervals: paper-offset's 2 s (2000) solve takes 14 s this
# way against 26 s from the closed loop, but paper-origin's 0.5 s (500), a 26 ms bang-bang
# manoeuvre that 4 ms intervals cannot resolve, 12-17 s against 2.5 s (measured on the loaded
# 2-core machine).
COARSE_FROM = 1000


def _casadi():
    return load_casadi("wmr_gym.bounds")


@dataclass(frozen=True)
class Replay:
    """The bound's torque sequence run through the kernel (:func:`wmr_gym.simulate` in torque
    mode): ``end_state`` is the largest difference between the optimiser's and the kernel's
    final state (m, rad, m/s, rad/s); ``value`` for the cost is the relative difference of the
    kernel's cost from the bound, and for a time how far the kernel's final state is outside
    the target (m or rad, 0 inside the band); ``trajectory`` is the kernel's run."""

    end_state: float
    value: float
    trajectory: Trajectory = field(repr=False)

    def to_dict(self) -> dict:
        return {"end_state": self.end_state, "value": self.value}


@dataclass(frozen=True)
class Bound:
    """One optimal open-loop bound.

    Attributes:
        kind: ``"minimum_time_band"``, ``"minimum_time_exact"`` or ``"minimum_cost"``.
        scenario: the scenario's name; ``torque_limit`` [N m per wheel].
        value: the bound: seconds for a time, cost units for the cost.
        torques: (N + 1, 3) rows (t [s], tau_R [N m], tau_L [N m]): row i's torques are held
            from its t to the next row's; the last row holds the final time and NaN torques.
        residual: the replay check (:class:`Replay`).
        intervals: N; ``step`` h [s]; ``window`` T_w [s] for the cost, None for a time.
        convergence: the same problem on 2N intervals of h / 2: ``{"intervals", "value",
            "relative_change"}``, and for the cost ``{"window_doubled", "value_doubled",
            "window_change"}`` (the bound over 2 T_w).
        seconds: wall time of the solves [s].
    """

    kind: str
    scenario: str
    torque_limit: float
    value: float
    torques: np.ndarray = field(repr=False)
    residual: Replay
    intervals: int
    step: float
    window: float | None
    convergence: dict
    seconds: float

    def held_torques(self) -> np.ndarray:
        """(N, 2) torques (tau_R, tau_L) [N m], one row per interval."""
        return self.torques[:-1, 1:]


def _reference(sc: Scenario, t: np.ndarray) -> np.ndarray:
    """(len(t), 7) rows (x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot)."""
    return np.atleast_2d(sc.reference(np.asarray(t, dtype=float)))


# ------------------------------------------------------------------ guesses
def _guess(sc: Scenario, torque_limit: float, dt: float, guess) -> Trajectory:
    """The run an initial guess comes from: ``guess`` itself if it is a Trajectory (of the
    scenario, at ``dt``), else the closed loop of ``guess`` = (controller, gains), by default
    :data:`GUESS_GAINS`."""
    if isinstance(guess, Trajectory):
        if guess.scenario != sc.name or not math.isclose(guess.dt, dt):
            raise ValueError(f"a guess trajectory must be of {sc.name} at dt = {dt!r} s")
        return guess
    controller, gains = guess if guess is not None else (GUESS_CONTROLLER, GUESS_GAINS)
    return simulate(sc, controller, gains, torque_limit=torque_limit, dt=dt)


def _states(tr: Trajectory) -> np.ndarray:
    return tr.data[:, [COLUMN.x, COLUMN.y, COLUMN.theta, COLUMN.v, COLUMN.omega]]


def _torques(tr: Trajectory) -> np.ndarray:
    return tr.data[:-1, [COLUMN.tau_r, COLUMN.tau_l]]


def _subdivided(ca, sc, states, torques, h, k):
    """States and torques for intervals h / k from a solution on intervals h: each interval's
    torques held over its k sub-intervals, integrated by RK4 from that interval's node, so the
    guess is continuous inside every interval even where the motion is open-loop unstable (a
    replay of the whole sequence would drift from the nodes there)."""
    n = torques.shape[0]
    step = rk4_step(ca, sc.plant.coefficients().tolist()).map(n)
    tau = np.repeat(torques, k, axis=0)
    fine = np.empty((k * n + 1, 5))
    x = states[:-1].T
    for j in range(k):
        fine[j::k][:n] = x.T
        x = np.asarray(step(x, torques.T, np.full((1, n), h / k)))
    fine[-1] = states[-1]
    return fine, tau


def _coarsened(states, torques, k):
    """Every k-th state and the mean torques over each k intervals (a guess on intervals k h)."""
    n = torques.shape[0] // k
    return states[: k * n + 1 : k], torques[: k * n].reshape(n, k, 2).mean(axis=1)


# ------------------------------------------------------------------ solving
def _solve(ca, w, lbw, ubw, w0, f, g, lbg, ubg, warm=False):
    nlp = {"x": w, "f": f, "g": g}
    options = {**IPOPT_OPTIONS, **(WARM_OPTIONS if warm else {})}
    solver = ca.nlpsol("bound", "ipopt", nlp, {"ipopt": options, "print_time": False})
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    status = solver.stats()["return_status"]
    if status == "NonIpopt_Exception_Thrown":
        # the problem's functions are fixed expressions that cannot raise: this is CasADi's
        # KeyboardInterruptException (Ctrl-C, or SIGTERM under python -m tune), swallowed
        raise KeyboardInterrupt
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        raise RuntimeError(f"IPOPT did not converge: {status}")
    return np.asarray(sol["x"]).ravel()


def _cost_problem(ca, sc, torque_limit, h, n, x_guess, u_guess, weights, warm=False):
    """Least cost over n intervals of h; returns (value, states (n+1, 5), torques (n, 2))."""
    coef = sc.plant.coefficients().tolist()
    step = rk4_step(ca, coef).map(n)
    err = frame_error_function(ca).map(n + 1)
    t = h * np.arange(n + 1)
    ref = frame_rows(_reference(sc, t))
    # one column per node, (x, y, theta, v, omega, tau_R, tau_L, P, Q): a banded KKT system.
    # P >= e_p and Q >= |e3| (equal at the optimum); node 0's have no weight and no slack, and
    # the last node's torques are never applied. Q >= |e3| is written one of two exact ways,
    # chosen by the guess: Q >= +/- atan2(sin e3, cos e3), regular at e3 = 0 where the robot
    # settles, unless the guess turns the robot round (|e3| >= pi / 2 somewhere); then
    # cos Q <= cos e3 (with Q >= 0), smooth where atan2 jumps by 2 pi. (Mixing the two node by
    # node converges too, but in several times more iterations on paper-offset.)
    W = ca.MX.sym("W", 9, n + 1)
    X, U, P, Q = W[:5, :], W[5:7, :-1], W[7, 1:], W[8, 1:]
    E = err(X, ca.DM(ref))[:, 1:]
    trap = np.full(n + 1, h)  # the kernel's trapezoid rule (record_sample)
    trap[[0, -1]] = 0.5 * h
    tw = (trap * t)[None, 1:]
    itae_p = ca.mtimes(P, ca.DM(tw.T))
    itae_h = ca.mtimes(Q, ca.DM(tw.T))
    energy = h * ca.sumsqr(U)
    J = weighted_cost(weights.position, weights.heading, weights.energy, itae_p, itae_h, energy)
    x_init = x_guess.T
    e_guess = np.asarray(err(x_init, ref))[:, 1:]
    p_guess = np.hypot(e_guess[0], e_guess[1])
    q_guess = np.abs(np.arctan2(e_guess[3], e_guess[2]))
    turns = bool(np.any(q_guess >= 0.5 * math.pi))
    j_guess = float(
        weighted_cost(
            weights.position,
            weights.heading,
            weights.energy,
            float(tw[0] @ p_guess),
            float(tw[0] @ q_guess),
            h * float(np.sum(u_guess**2)),
        )
    )
    scale = 1.0 / max(j_guess, 1e-12)
    defects = step(X[:, :-1], U, ca.DM(np.full((1, n), h))) - X[:, 1:]
    g = ca.vertcat(
        ca.vec(defects),
        ca.vec(P**2 - E[0, :] ** 2 - E[1, :] ** 2),
        *heading_slack(ca, E, Q, turns),
    )
    m = (2 if turns else 3) * n  # the inequalities
    lbg = np.zeros(5 * n + m)
    ubg = np.concatenate([np.zeros(5 * n), np.full(m, np.inf)])
    w = ca.vec(W)
    lb = np.full((9, n + 1), -np.inf)
    ub = np.full((9, n + 1), np.inf)
    lb[:5, 0] = ub[:5, 0] = sc.initial_state()
    lb[5:7, :], ub[5:7, :] = -torque_limit, torque_limit
    lb[5:7, -1] = ub[5:7, -1] = 0.0
    lb[7:, :] = 0.0
    lb[7:, 0] = ub[7:, 0] = 0.0
    w0 = np.zeros((9, n + 1))
    w0[:5] = x_init
    w0[5:7, :-1] = u_guess.T
    w0[7, 1:] = p_guess * 1.0001 + 1e-9
    w0[8, 1:] = q_guess * 1.0001 + 1e-9
    lbw, ubw, w0 = lb.ravel("F"), ub.ravel("F"), w0.ravel("F")
    sol = _solve(ca, w, lbw, ubw, w0, scale * J, g, lbg, ubg, warm)
    cols = sol.reshape((n + 1, 9))
    X_opt, U_opt = cols[:, :5], cols[:-1, 5:7]
    value = float(ca.Function("J", [w], [J])(sol))
    return value, X_opt, U_opt


def _coarse_to_fine(ca, sc, torque_limit, h, n, x_guess, u_guess, weights, warm=False):
    """:func:`_cost_problem` on n intervals of h, started from the optimum on intervals of
    COARSEN h (itself started from the guess) where n allows it and that problem converges."""
    if not warm and n % COARSEN == 0 and n >= COARSE_FROM:
        xc, uc = _coarsened(x_guess, u_guess, COARSEN)
        try:
            _, xc, uc = _cost_problem(
                ca, sc, torque_limit, COARSEN * h, n // COARSEN, xc, uc, weights, warm
            )
        except RuntimeError:
            pass  # the fine problem from the guess itself
        else:
            x_guess, u_guess = _subdivided(ca, sc, xc, uc, COARSEN * h, COARSEN)
    return _cost_problem(ca, sc, torque_limit, h, n, x_guess, u_guess, weights, warm)


def _terminal(ca, err, x_end, ref_row, delta, exact):
    """Constraints (g, lbg, ubg) on the final state ``x_end`` against the reference at
    T = T0 + delta, linearised about T0 (``ref_row`` = the reference state at T0): the line's
    position and the velocities are linear in t, the heading advances at omega_r."""
    x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot = ref_row
    th = th_r + w_r * delta
    ref = ca.vertcat(
        x_r + v_r * math.cos(th_r) * delta,
        y_r + v_r * math.sin(th_r) * delta,
        ca.cos(th),
        ca.sin(th),
    )
    e1, e2, c3, s3 = ca.vertsplit(err(x_end, ref))
    if exact:
        g = ca.vertcat(
            e1,
            e2,
            s3,
            c3,
            x_end[STATE.v] - (v_r + v_r_dot * delta),
            x_end[STATE.omega] - (w_r + w_r_dot * delta),
        )
        return g, [0, 0, 0, 0, 0, 0], [0, 0, 0, np.inf, 0, 0]
    tight = 1.0 - BAND_MARGIN
    sh = math.sin(TRACKING_TOLERANCE_HEADING * tight)
    g = ca.vertcat(e1**2 + e2**2, s3, c3)
    return g, [0, -sh, 0], [(TRACKING_TOLERANCE_POSITION * tight) ** 2, sh, np.inf]


def target_miss(sc: Scenario, state: np.ndarray, t: float, exact: bool) -> float:
    """How far ``state`` at time t [s] is outside the target: the band (0 inside), or for
    ``exact`` the largest of |e1|, |e2|, |e3|, |v - v_r|, |omega - omega_r| (m, rad, m/s, rad/s)."""
    x_r, y_r, th_r, v_r, w_r, _, _ = _reference(sc, [t])[0]
    e1, e2, c3, s3 = frame_error.py_func(
        x_r - state[0],
        y_r - state[1],
        math.cos(state[2]),
        math.sin(state[2]),
        math.cos(th_r),
        math.sin(th_r),
    )
    e3 = math.atan2(s3, c3)
    if exact:
        return float(max(abs(e1), abs(e2), abs(e3), abs(state[3] - v_r), abs(state[4] - w_r)))
    return float(
        max(
            math.hypot(e1, e2) - TRACKING_TOLERANCE_POSITION,
            abs(e3) - TRACKING_TOLERANCE_HEADING,
            0.0,
        )
    )


def _time_problem(ca, sc, torque_limit, h_max, n, x_guess, u_guess, t_guess, exact, warm=False):
    """Least T with n intervals of h = T / n <= h_max; returns (T, states, torques)."""
    coef = sc.plant.coefficients().tolist()
    step = rk4_step(ca, coef).map(n)
    err = frame_error_function(ca)
    # one column per node, (x, y, theta, v, omega, tau_R, tau_L, h): h repeated on every node
    # (h_k+1 = h_k) keeps the KKT system banded, where one shared T would couple every node.
    W = ca.MX.sym("W", 8, n + 1)
    X, U, H = W[:5, :], W[5:7, :-1], W[7, :]
    t0 = t_guess
    w0 = np.zeros((8, n + 1))
    w0[:5] = x_guess.T
    w0[5:7, :-1] = u_guess.T
    w0[7] = t_guess / n
    lb = np.full((8, n + 1), -np.inf)
    ub = np.full((8, n + 1), np.inf)
    lb[:5, 0] = ub[:5, 0] = sc.initial_state()
    lb[5:7, :], ub[5:7, :] = -torque_limit, torque_limit
    lb[5:7, -1] = ub[5:7, -1] = 0.0
    lb[7], ub[7] = 1e-3 * h_max, h_max
    for _ in range(8):  # re-linearise the reference at the new final time until it holds
        ref_row = _reference(sc, [t0])[0]
        T = n * H[0]
        g_end, lo, hi = _terminal(ca, err, X[:, -1], ref_row, T - t0, exact)
        g = ca.vertcat(ca.vec(step(X[:, :-1], U, H[:-1]) - X[:, 1:]), ca.vec(H[1:] - H[:-1]), g_end)
        lbg = np.concatenate([np.zeros(6 * n), lo])
        ubg = np.concatenate([np.zeros(6 * n), hi])
        sol = _solve(
            ca,
            ca.vec(W),
            lb.ravel("F"),
            ub.ravel("F"),
            w0.ravel("F"),
            T / t_guess,
            g,
            lbg,
            ubg,
            warm,
        )
        cols = sol.reshape((n + 1, 8))
        t_opt = n * cols[0, 7]
        if abs(t_opt - t0) <= 1e-12 or target_miss(sc, cols[-1, :5], t_opt, exact) <= 1e-9:
            break
        t0, w0 = t_opt, sol.reshape((n + 1, 8)).T
    else:
        raise RuntimeError("the final-time reference did not converge in 8 linearisations")
    return float(t_opt), cols[:, :5], cols[:-1, 5:7]


# ------------------------------------------------------------------ public API
def _checked(scenario, torque_limit, dt):
    sc = get_scenario(scenario)
    if sc.realism.active:
        raise ValueError("bounds are for the ideal model; the scenario has realism options on")
    limit = validate_torque_limit(torque_limit)
    if not math.isfinite(limit):
        raise ValueError("a bound needs a finite torque_limit [N m per wheel]")
    return sc, limit, validate_dt(dt)


def _sequence(h: float, torques: np.ndarray) -> np.ndarray:
    n = torques.shape[0]
    out = np.full((n + 1, 3), np.nan)
    out[:, 0] = h * np.arange(n + 1)
    out[:-1, 1:] = torques
    return out


def _replay(sc, torques, limit, h, states, value_of):
    tr = replay_torques(sc, torques, torque_limit=limit, dt=h)
    if tr.diverged:
        raise RuntimeError("the optimal torque sequence diverges in the kernel")
    end = float(np.max(np.abs(_states(tr)[-1] - states[-1])))
    return Replay(end_state=end, value=value_of(tr), trajectory=tr)


def minimum_time(
    scenario: str | Scenario,
    torque_limit: float,
    *,
    exact: bool = False,
    dt: float = 1e-3,
    guess: tuple[str, Any] | None = None,
) -> Bound:
    """The least time [s] in which the robot, from the scenario's initial state and with wheel
    torques within +/- ``torque_limit`` [N m], can be inside the tracking band (e_p <= 0.02 m,
    |e3| <= 0.02 rad) or, with ``exact``, exactly on the reference with its velocities.

    The time is free; the torques are held over N intervals of h = T / N <= ``dt`` [s], N the
    samples the run ``guess`` takes to get there, which also gives the initial guess: a
    Trajectory of the scenario at ``dt`` (such as :func:`minimum_cost`'s replay) or the closed
    loop of (controller, gains). By default the band starts from the closed loop of
    :data:`GUESS_GAINS` and ``exact`` from the replay of a least-cost sequence over the first
    cost window (one cost solve: a far better start than a closed loop that settles slowly).
    ``convergence`` holds the same problem on 2N intervals.
    """
    sc, limit, dt = _checked(scenario, torque_limit, dt)
    ca = _casadi()
    started = time.perf_counter()
    loop = (
        _cost_start(ca, sc, limit, dt) if exact and guess is None else _guess(sc, limit, dt, guess)
    )
    n = _arrival(sc, loop, exact)
    x, u = _states(loop)[: n + 1], _torques(loop)[:n]
    value, states, torques = _time_problem(ca, sc, limit, dt, n, x, u, n * dt, exact)
    x2, u2 = _subdivided(ca, sc, states, torques, value / n, 2)
    value2, _, _ = _time_problem(ca, sc, limit, dt / 2, 2 * n, x2, u2, value, exact, True)
    h = value / n
    residual = _replay(
        sc, torques, limit, h, states, lambda tr: target_miss(sc, _states(tr)[-1], value, exact)
    )
    return Bound(
        kind="minimum_time_exact" if exact else "minimum_time_band",
        scenario=sc.name,
        torque_limit=limit,
        value=value,
        torques=_sequence(h, torques),
        residual=residual,
        intervals=n,
        step=h,
        window=None,
        convergence={
            "intervals": 2 * n,
            "value": value2,
            "relative_change": abs(value2 - value) / value,
        },
        seconds=time.perf_counter() - started,
    )


def _arrival(sc: Scenario, loop: Trajectory, exact: bool) -> int:
    """The first sample at which the closed loop ``loop`` is on target (band, or within
    EXACT_TOLERANCE of the reference for ``exact``)."""
    ref = _reference(sc, loop["t"])
    ep = np.hypot(loop["e1"], loop["e2"])
    eh = np.abs(loop["e3"])
    if exact:
        speed = np.maximum(np.abs(loop["v"] - ref[:, 3]), np.abs(loop["omega"] - ref[:, 4]))
        hit = (ep <= EXACT_TOLERANCE) & (eh <= EXACT_TOLERANCE) & (speed <= 10 * EXACT_TOLERANCE)
    else:
        hit = (ep <= TRACKING_TOLERANCE_POSITION) & (eh <= TRACKING_TOLERANCE_HEADING)
    hit[0] = False
    if not hit.any():
        raise RuntimeError(
            f"the initial-guess closed loop never reaches the {'reference' if exact else 'band'}"
            f" on {sc.name} within {sc.duration:g} s; pass another guess"
        )
    return int(np.argmax(hit))


def minimum_cost(
    scenario: str | Scenario,
    torque_limit: float,
    *,
    window: float | None = None,
    dt: float = 1e-3,
    weights: CostWeights | None = None,
    guess: tuple[str, Any] | None = None,
    parallel: bool = False,
) -> Bound:
    """The least tuning cost (``weights``, default :class:`~wmr_gym.cost.CostWeights`) over
    [0, ``window``] [s] of wheel torques within +/- ``torque_limit`` [N m], held over the
    simulator's samples of ``dt`` [s] and scored by the kernel's rules.

    ``window`` None chooses it: the first of 0.5 s, 1 s, 2 s, ... (from the guess's settling
    time) for which doubling it changes the bound by less than :data:`WINDOW_CHANGE`, or the
    scenario's whole duration (the horizon of every controller's cost) when a doubling
    multiplies the bound by :data:`UNSETTLED` or more, or no doubling fits in the duration.
    ``convergence`` holds the bound over twice the window and on 2N intervals of dt / 2.
    ``parallel`` solves each candidate window's 2N check in a child process while this one
    solves its doubled window (two cores; the same numbers, sooner).
    """
    sc, limit, dt = _checked(scenario, torque_limit, dt)
    w = CostWeights() if weights is None else weights
    ca = _casadi()
    started = time.perf_counter()
    loop = _guess(sc, limit, dt, guess)

    def solve(span, shorter=None):
        """The bound over ``span`` [s], from the guess, or warm from the ``shorter`` window's
        optimum continued by the guess's tail (both settled there, so nearly continuous)."""
        n = round(span / dt)
        x, u = _states(loop)[: n + 1], _torques(loop)[:n]
        if shorter is not None:
            m = shorter[2].shape[0]
            x, u = np.vstack([shorter[1], x[m + 1 :]]), np.vstack([shorter[2], u[m:]])
        return _coarse_to_fine(ca, sc, limit, dt, n, x, u, w, warm=shorter is not None)

    checks = {}  # the wall time [s] of the last window-doubling check and of the 2N check
    beside = []  # (candidate, its 2N check in a child process) when parallel

    def doubled_of(span, best):
        if 2 * span > sc.duration + 1e-12:
            return None
        if parallel:
            for _, earlier in beside:  # a candidate being doubled again is not the bound
                earlier.kill()
            beside.append((best, Background(_halved_value, sc, limit, dt, best[1], best[2], w)))
        begun = time.perf_counter()
        doubled = solve(2 * span, best)
        checks["seconds_doubled"] = time.perf_counter() - begun
        return doubled

    try:
        span, rule, best, doubled, tried = _window(sc, loop, window, dt, solve, doubled_of)
        value, states, torques = best
        child = next((bg for candidate, bg in beside if candidate is best), None)
        value2, checks["seconds_2n"] = (
            child.result() if child else _halved_value(sc, limit, dt, states, torques, w)
        )
    finally:
        for _, bg in beside:
            bg.kill()
    n = torques.shape[0]

    def relative_gap(tr):
        return abs(float(w.running(**_integrals(tr))) - value) / value

    residual = _replay(sc, torques, limit, dt, states, relative_gap)
    convergence = {
        "window_rule": rule,
        "windows_tried": tried,  # [window [s], bound] of every window solved, in order
        "intervals": 2 * n,
        "value": value2,
        "relative_change": abs(value2 - value) / value,
    }
    if doubled is not None:
        convergence.update(
            window_doubled=2 * span,
            value_doubled=doubled[0],
            window_change=(doubled[0] - value) / value,
        )
    convergence.update(checks if doubled is not None else {"seconds_2n": checks["seconds_2n"]})
    return Bound(
        kind="minimum_cost",
        scenario=sc.name,
        torque_limit=limit,
        value=value,
        torques=_sequence(dt, torques),
        residual=residual,
        intervals=n,
        step=dt,
        window=span,
        convergence=convergence,
        seconds=time.perf_counter() - started,
    )


def _window(sc, loop, window, dt, solve, doubled_of):
    """The cost window and its bound: (span [s], rule, best, doubled, tried), best and doubled
    (or None) each (value, states, torques); see :func:`minimum_cost`."""
    if window is None:
        span, rule = _first_window(sc, loop), "settled"
        best = solve(span)
        tried = [[span, best[0]]]
        while True:
            doubled = doubled_of(span, best)
            if doubled is not None:
                tried.append([2 * span, doubled[0]])
            if doubled is not None and abs(doubled[0] - best[0]) < WINDOW_CHANGE * best[0]:
                break
            if doubled is None or doubled[0] >= UNSETTLED * best[0]:
                # the errors do not settle (or no doubling fits): no shorter window is known to
                # hold the cost, so the bound is taken over the controllers' whole horizon,
                # which needs no settling argument
                if doubled is not None and 2 * span >= sc.duration - 1e-12:
                    best = doubled
                elif span < sc.duration - 1e-12:
                    best = solve(sc.duration, doubled or best)
                    tried.append([sc.duration, best[0]])
                span, doubled, rule = sc.duration, None, "horizon"
                break
            span, best = 2 * span, doubled
    else:
        span, rule = dt * horizon_steps_within(window, dt, sc.duration), "given"
        best = solve(span)
        doubled = doubled_of(span, best)
        tried = [[span, best[0]]] + ([[2 * span, doubled[0]]] if doubled is not None else [])
    return span, rule, best, doubled, tried


def _halved_value(sc, limit, dt, states, torques, weights) -> tuple[float, float]:
    """The 2N check of an optimum on N intervals of dt: the bound on 2N intervals of dt / 2 from
    that optimum subdivided, and its wall time [s] (module level, so a child process runs it)."""
    ca = _casadi()
    begun = time.perf_counter()
    n = torques.shape[0]
    x2, u2 = _subdivided(ca, sc, states, torques, dt, 2)
    value2, _, _ = _cost_problem(ca, sc, limit, dt / 2, 2 * n, x2, u2, weights)
    return value2, time.perf_counter() - begun


def _first_window(sc: Scenario, loop: Trajectory) -> float:
    """The first cost window tried [s]: the first of 0.5 s, 1 s, 2 s, ... at least the closed
    loop's settling time, at most the scenario's duration."""
    span = 0.5
    while span < loop.metrics["settling_time_tracking"] and 2 * span <= sc.duration:
        span *= 2
    return span


def _cost_start(ca, sc: Scenario, limit: float, dt: float) -> Trajectory:
    """The kernel's replay of the least cost over the first window from the default closed
    loop (one solve, without the window and 2N checks): :func:`minimum_time`'s default start
    for ``exact``, from which IPOPT needs a few iterations where from the closed loop it needs
    minutes."""
    loop = _guess(sc, limit, dt, None)
    n = round(_first_window(sc, loop) / dt)
    x, u = _states(loop)[: n + 1], _torques(loop)[:n]
    _, _, torques = _coarse_to_fine(ca, sc, limit, dt, n, x, u, CostWeights())
    return replay_torques(sc, torques, torque_limit=limit, dt=dt)


def _integrals(tr: Trajectory) -> dict:
    m = tr.metrics
    return {k: m[k] for k in ("itae_position", "itae_heading", "energy")}


def horizon_steps_within(window: float, dt: float, duration: float) -> int:
    """Steps of ``dt`` in the cost window [s]: a whole number, the window at most ``duration``."""
    positive("window", window, "s")
    if window > duration:
        raise ValueError(f"window {window!r} s is longer than the scenario's {duration:g} s")
    return whole_steps("window", window, dt)
