"""``python -m tune reproduce``: the paper's experiments (sec. 5-6) re-run in this model.

Writes ``results/paper_reproduction.md`` and its figures in ``results/figures/``. Every number in
the report is measured or computed by this command from the model, the gains and the simulated
runs; the only numbers typed in are the paper's claims (``PAPER_*``), stated beside what is
measured, and the experiments' settings (time steps, the pole-placement target).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy import signal

import wmr_gym
from wmr_gym.analysis import pid_loop_poles
from wmr_gym.controllers import Gains
from wmr_gym.simulation import Trajectory

from ..files.writers import write_text
from ..report.figures import pyplot, save_figure
from ..report.trajectory import plot_run

# What the paper reports (abstract and sec. 7): peak torque [N m] and the PID's settling time [s].
PAPER_PEAK_TORQUE = {"backstepping": 0.8, "pid": 0.3}
PAPER_PID_SETTLING_TIME = 10.0
PAPER_CLAIMS = {
    "backstepping": "velocity errors settle 'close to 0 s'; "
    f"peak torque {PAPER_PEAK_TORQUE['backstepping']:g} N m",
    "pid": f"settling time {PAPER_PID_SETTLING_TIME:g} s; "
    f"peak torque {PAPER_PEAK_TORQUE['pid']:g} N m",
}
DT = 1e-3  # s: the step of every run but the fine one
FINE_DT = 1e-4  # s: paper-offset again, to show the outcome depends on the step
PID_DESIGN_SETTLING_TIME = 4.0  # s: the pole-placement target (2% criterion, paper eq. 15)


@dataclass
class Case:
    scenario: str
    controller: str
    label: str
    gains: Gains
    dt: float

    @property
    def slug(self) -> str:
        return f"{self.scenario}_{self.label}_dt{self.dt:g}".replace(".", "p").replace("-", "_")


def _design(params: wmr_gym.RobotParams) -> wmr_gym.PIDGains:
    """The pole-placement PID (eq. 13-16) for ``PID_DESIGN_SETTLING_TIME``."""
    return wmr_gym.design_pid(params, settling_time=PID_DESIGN_SETTLING_TIME)


def _cases() -> list[Case]:
    params = wmr_gym.RobotParams.paper()
    sets = [
        ("backstepping", "backstepping-paper", wmr_gym.BacksteppingGains.paper()),
        ("pid", "pid-hand-tuned", wmr_gym.PIDGains.paper()),
        ("pid", "pid-pole-placement", _design(params)),
    ]
    cases = [Case("paper-origin", c, lab, g, DT) for c, lab, g in sets]
    for dt in (DT, FINE_DT):
        cases += [Case("paper-offset", c, lab, g, dt) for c, lab, g in sets]
    return cases


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def _poles(p: np.ndarray) -> str:
    parts = []
    for z in sorted(p, key=lambda z: (z.real, z.imag)):
        if abs(z.imag) < 1e-9:
            parts.append(f"{z.real:.3g}")
        elif z.imag > 0:
            parts.append(f"{z.real:.3g} ± {z.imag:.3g}j")
    return ", ".join(parts)


def _ms(dt: float) -> str:
    return f"{dt * 1e3:g} ms"


def _count(n: int) -> str:
    return {0: "none", 1: "one", 2: "two", 3: "three", 4: "four"}.get(n, str(n))


def _two_percent_settling(t: np.ndarray, y: np.ndarray, final: float = 1.0) -> float:
    outside = np.nonzero(np.abs(y - final) > 0.02 * abs(final))[0]
    return 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, t.size - 1)])


def _uncoupled_loops_figure(path: str, gains: Gains) -> dict[str, float]:
    """Step responses of each PID on its own linear plant (paper fig. 10: no coupling)."""
    params = wmr_gym.RobotParams.paper()
    A, B = wmr_gym.linearize(params)
    t = np.linspace(0.0, 10.0, 5001)
    loops = {
        "loop 1 (v)": (B[0, 0], A[0, 0], gains.kp1, gains.ki1, gains.kd1),
        "loop 2 (omega)": (B[1, 0], A[1, 1], gains.kp2, gains.ki2, gains.kd2),
    }
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    settling = {}
    for name, (b, a, kp, ki, kd) in loops.items():
        num = b * np.array([kd, kp, ki])
        den = np.array([1.0, -a, 0.0]) + num
        _, y = signal.step(signal.lti(np.trim_zeros(num, "f"), den), T=t)
        settling[name] = _two_percent_settling(t, y)
        ax.plot(t, 1.0 - y, label=f"{name}: 2% settling {settling[name]:.2f} s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("velocity error after a unit step in the command")
    ax.set_title("pole-placement PID on the uncoupled linear loops (eq. 12-16)")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)
    return settling


def run_reproduction(out_dir: str = "results") -> str:
    """Run every case, write the figures and the report; returns the report's path."""
    fig_dir = os.path.join(out_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    params = wmr_gym.RobotParams.paper()
    runs = []
    for case in _cases():
        traj = wmr_gym.simulate(case.scenario, case.controller, case.gains, dt=case.dt)
        runs.append((case, traj))
        plot_run(
            traj,
            os.path.join(fig_dir, f"{case.slug}.png"),
            f"{case.label} on {case.scenario}, dt = {case.dt:g} s",
        )
    design = _design(params)
    uncoupled = _uncoupled_loops_figure(os.path.join(fig_dir, "pid_design_uncoupled.png"), design)
    poles = {
        "hand-tuned": pid_loop_poles(params, wmr_gym.PIDGains.paper()),
        "pole-placement": pid_loop_poles(params, design),
    }
    limited = {
        f"{label}, {PAPER_PEAK_TORQUE[c]:g} N m": wmr_gym.simulate(
            "paper-origin", c, g, torque_limit=PAPER_PEAK_TORQUE[c], dt=DT
        ).metrics
        for c, label, g in (
            ("backstepping", "backstepping-paper", wmr_gym.BacksteppingGains.paper()),
            ("pid", "pid-hand-tuned", wmr_gym.PIDGains.paper()),
        )
    }
    text = _report(runs, uncoupled, poles, limited, design, params)
    path = os.path.join(out_dir, "paper_reproduction.md")
    write_text(path, text)
    return path


def _row(runs: list[tuple[Case, Trajectory]], scenario: str, label: str, dt: float = DT):
    """The (case, trajectory) of one row of the table."""
    return next((c, t) for c, t in runs if (c.scenario, c.label, c.dt) == (scenario, label, dt))


def _report(runs, uncoupled, poles, limited, design, params) -> str:
    rows = [(case, traj.metrics) for case, traj in runs]
    horizons = sorted({wmr_gym.get_scenario(case.scenario).duration for case, _ in runs})
    L = []
    L.append("# Reproduction of the paper's experiments\n")
    L.append(
        "Generated by `python -m tune reproduce` (do not edit by hand). Model, parameter set and "
        "sign conventions: `docs/model.md`. Fixed-step RK4 with the "
        "controller sampled and held once per step; no torque limit unless stated; "
        f"{' / '.join(f'{h:g}' for h in horizons)} s horizon.\n"
    )
    L.append("## Measured against the paper's statements\n")
    L.append(
        "| scenario | controller (gains) | dt [s] | diverged | settling, velocity 2% [s] | "
        "settling, tracking [s] | peak torque [N m] | final e_p [m] | paper says |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|")
    for case, m in rows:
        L.append(
            f"| {case.scenario} | {case.label} | {case.dt:g} | {'yes' if m['diverged'] else 'no'} "
            f"| {_fmt(m['settling_time_velocity'])} | {_fmt(m['settling_time_tracking'])} "
            f"| {_fmt(m['peak_torque'])} | {_fmt(m['final_position_error'])} "
            f"| {PAPER_CLAIMS[case.controller]} |"
        )
    L.append(
        "\nA diverged run's settling times are the horizon by definition; its other figures cover "
        "the samples before divergence. Figures: `results/figures/`, one per row, e.g. "
        f"`{rows[0][0].slug}.png` "
        "(path = paper fig. 4/7/12, tracking errors = fig. 5/8/13, velocity errors = fig. 6/9/14, "
        "plus the torques).\n"
    )
    L.append(
        "With per-wheel torque limits at the paper's reported peaks "
        f"(paper-origin, dt = {_ms(DT)}):\n"
    )
    L.append(
        "| run | settling, velocity [s] | settling, tracking [s] | peak torque [N m] | diverged |"
    )
    L.append("|---|---|---|---|---|")
    for lab, m in limited.items():
        L.append(
            f"| {lab} | {_fmt(m['settling_time_velocity'])} | {_fmt(m['settling_time_tracking'])} "
            f"| {_fmt(m['peak_torque'])} | {'yes' if m['diverged'] else 'no'} |"
        )
    L.append("\n## Why the numbers differ\n")
    L.append(backstepping_origin(*_row(runs, "paper-origin", "backstepping-paper")))
    L.append(_pid_hand_tuned(*_row(runs, "paper-origin", "pid-hand-tuned"), poles["hand-tuned"]))
    L.append(_pid_design(uncoupled, poles["pole-placement"], design, params))
    L.append(
        _step_size(
            _row(runs, "paper-offset", "backstepping-paper", DT)[1],
            _row(runs, "paper-offset", "backstepping-paper", FINE_DT)[1],
            params,
        )
    )
    L.append("## Linearised loop poles (1/s)\n")
    L.append("| PID gains | velocity loop | yaw-rate loop | along-track loop | lateral loop |")
    L.append("|---|---|---|---|---|")
    for name, p in poles.items():
        L.append(
            f"| {name} | {_poles(p['velocity'])} | {_poles(p['yaw_rate'])} "
            f"| {_poles(p['along_track'])} | {_poles(p['lateral'])} |"
        )
    L.append("")
    return "\n".join(L)


def _peak_torque_sample(traj: Trajectory) -> int:
    """The sample at which max(|tau_R|, |tau_L|) peaks (the metric ``peak_torque``)."""
    return int(np.argmax(np.maximum(np.abs(traj["tau_r"]), np.abs(traj["tau_l"]))))


def backstepping_origin(case: Case, traj: Trajectory) -> str:
    m, g = traj.metrics, case.gains
    claim = PAPER_PEAK_TORQUE["backstepping"]
    peak = _peak_torque_sample(traj)
    return (
        f"**Backstepping, paper-origin.** The velocity errors settle in "
        f"{_fmt(m['settling_time_velocity'])} s, which agrees with 'close to 0 s': the backstepping "
        f"law cancels the model exactly, so z1, z2 decay at K4 = {g.k4:g} and K5 = {g.k5:g} 1/s. "
        f"The peak torque is {_fmt(m['peak_torque'])} N m, "
        f"{'above' if m['peak_torque'] > claim else 'at or below'} the paper's {claim:g} N m. It "
        f"occurs at t = {traj['t'][peak]:g} s, where the robot faces "
        f"{np.degrees(traj['e3'][peak]):.0f} deg away from the line: omega_c = K3 v_r sin(e3) "
        f"asks for {traj['omega_c'][peak]:.1f} rad/s at once and the yaw loop (K5 = {g.k5:g}) "
        "demands the torque for that step change. The paper's model parameters are not published "
        "(`docs/model.md` reconstructs one set from eq. 10-12), and only (a, m r, I/m, L) shape this "
        "peak, so a different set or a torque limit in the paper's Simulink model explains the "
        "gap; we do not adjust the model to match.\n"
    )


def _pid_hand_tuned(case: Case, traj: Trajectory, hp: dict) -> str:
    m, g = traj.metrics, case.gains
    unstable = int(np.sum(hp["lateral"].real > 0))
    return (
        f"**PID, hand-tuned gains (sec. 6.2).** On their own the velocity loops are stable (poles "
        f"{_poles(hp['velocity'])} and {_poles(hp['yaw_rate'])} 1/s), but the kinematic law closes "
        f"an outer loop around them. The linearised lateral loop (e2, e3 through K2 = {g.k2:g}, "
        f"K3 = {g.k3:g}, see `wmr_gym.analysis.pid_loop_poles`) has poles "
        f"{_poles(hp['lateral'])} 1/s: {_count(unstable)} in the right half-plane, so the heading "
        "oscillates with growing amplitude until the nonlinearity bounds it. In the simulation the "
        "tracked point (the centre of mass) stays near the line (final e_p = "
        f"{_fmt(m['final_position_error'])} m) while the body spins about it, and neither settling "
        f"time is reached in {wmr_gym.get_scenario(case.scenario).duration:g} s (velocity {_fmt(m['settling_time_velocity'])} s, "
        f"tracking {_fmt(m['settling_time_tracking'])} s; peak torque {_fmt(m['peak_torque'])} "
        f"N m). The paper reports a {PAPER_PID_SETTLING_TIME:g} s settling time and a "
        f"{PAPER_PEAK_TORQUE['pid']:g} N m peak; its own linear model says these gains cannot give "
        f"a settled response with K1-K3 = {g.k1:g}, {g.k2:g}, {g.k3:g}, so the printed result must "
        "come from a different model, gains or parameter set than the paper states. This is the "
        "gap the tuner (`python -m tune`) closes.\n"
    )


def _pid_design(uncoupled: dict, dp: dict, design: wmr_gym.PIDGains, params) -> str:
    a22 = wmr_gym.linearize(params)[0][1, 1]
    zero = -design.ki2 / design.kp2  # of kp2 s + ki2, the closed yaw-rate loop's numerator
    return (
        f"**PID, pole-placement design (eq. 15-16).** On the uncoupled linear loops (paper "
        f"fig. 10, `results/figures/pid_design_uncoupled.png`) the 2% settling times of the "
        f"unit-step responses are {_fmt(uncoupled['loop 1 (v)'])} s for loop 1, on the "
        f"{PID_DESIGN_SETTLING_TIME:g} s target, and {_fmt(uncoupled['loop 2 (omega)'])} s for "
        "loop 2: pole placement fixes the poles only, and loop 2's "
        f"{'negative' if design.kp2 < 0 else 'positive'} proportional gain (the open-loop pole at "
        f"-m a v / (m a^2 + I) = {a22:.3g} 1/s is faster than the target, so the design slows it) "
        f"leaves a closed-loop zero at {zero:+.3g} 1/s, in the "
        f"{'right' if zero > 0 else 'left'} half-plane, which stretches the response. Inside the "
        "kinematic loop (paper fig. 11) the design fails outright: the lateral loop has poles "
        f"{_poles(dp['lateral'])} 1/s. The paper's 'inappropriate behaviour at the end of the "
        "trajectory' is this instability.\n"
    )


def _step_size(coarse: Trajectory, fine: Trajectory, params) -> str:
    c = params.coriolis
    k1 = coarse.gains["k1"]
    v_coarse = float(np.max(np.abs(coarse["v"])))
    v_fine = float(np.max(np.abs(fine["v"])))
    w_coarse = np.abs(coarse["omega"])
    distance = float(np.hypot(coarse["e1"][0], coarse["e2"][0]))
    return (
        f"**paper-offset: dt = {_ms(coarse.dt)} against dt = {_ms(fine.dt)}.** Starting "
        f"{distance:.0f} m from the reference, K1 e1 commands about "
        f"{k1 * abs(coarse['e1'][0]):.0f} m/s and, with unbounded torque, both controllers "
        f"deliver it within milliseconds. At dt = {_ms(coarse.dt)} the robot is thrown backwards "
        f"(|v| = {v_coarse:.0f} m/s after {coarse.data.shape[0] - 1} steps). Driving backwards, "
        "the yaw term -(m a / (m a^2 + I)) v omega of eq. (9) is an unstable mode of rate "
        f"c|v| (c = {c:.2f} 1/m), here {c * v_coarse:.0f} 1/s: between two samples it grows by "
        f"up to exp({c * v_coarse * coarse.dt:.1f}), while the backstepping law cancels it only at "
        f"the sampling instants and the PID not at all. |omega| goes from "
        f"{w_coarse[1]:.3g} to {w_coarse[-1]:.3g} rad/s over the last steps and the run is "
        f"flagged diverged. At dt = {_ms(fine.dt)} the largest c|v| dt of the run is "
        f"{c * v_fine * fine.dt:.2f} (|v| up to {v_fine:.0f} m/s), the hold is short against the "
        "mode, and neither run diverges (backstepping settles; the hand-tuned PID keeps the "
        "lateral instability described above). The lesson: with unbounded torque the paper's "
        "gains make the closed loop so stiff that the outcome depends on the step size; a "
        "physical torque limit (or a much finer step) is part of the experiment, not a detail. "
        "The tuner therefore works under a torque limit.\n"
    )
