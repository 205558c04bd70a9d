"""Each layout is declared once: every consumer (kernel output, metrics_to_dict, the trajectory
record and its CSV, the observation and its space, the coefficient vector, the gain and memory
slots) agrees with its index table, checked through behaviour rather than by re-reading the
table. And the kernel's functions take a few named records, not long argument lists."""

from __future__ import annotations

import ast
import inspect
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wmr_gym
from wmr_gym import kernel
from wmr_gym.angles import angle_of
from wmr_gym.controllers import BacksteppingGains, PIDGains
from wmr_gym.envs.observation import OBS, observation_names
from wmr_gym.metrics import metrics_to_dict
from wmr_gym.params import COEF, COEFFICIENT_NAMES
from wmr_gym.simulation import build_batch

PACKAGE = Path(wmr_gym.__file__).parent


def test_metric_table_orders_the_rollout_dict_and_metrics_to_dict():
    out = wmr_gym.rollout("circle", "pid", PIDGains.paper().to_array(), torque_limit=0.3)
    assert tuple(out) == kernel.METRIC_NAMES == kernel.METRIC._fields
    row = np.arange(kernel.N_METRICS, dtype=float)
    row[kernel.METRIC.diverged] = 1.0
    named = metrics_to_dict(row)
    for name in kernel.METRIC_NAMES:
        expected = True if name == "diverged" else float(getattr(kernel.METRIC, name))
        assert named[name] == expected


def test_trajectory_columns_hold_what_their_names_say():
    """Time, state, torques and errors of a recorded run, recomputed from their definitions."""
    traj = wmr_gym.simulate("figure-eight", "backstepping", torque_limit=0.3)
    data = traj.data
    assert data.shape[1] == kernel.N_COLUMNS == len(traj.columns)
    np.testing.assert_array_equal(traj["t"], np.arange(data.shape[0]) * traj.dt)
    ref = traj_reference = wmr_gym.get_scenario("figure-eight").reference(traj["t"])
    x_r, y_r, th_r = traj_reference[:, 0], traj_reference[:, 1], traj_reference[:, 2]
    dx, dy = x_r - traj["x"], y_r - traj["y"]
    c, s = np.cos(traj["theta"]), np.sin(traj["theta"])
    np.testing.assert_allclose(traj["e1"], c * dx + s * dy, atol=1e-12)
    np.testing.assert_allclose(traj["e2"], -s * dx + c * dy, atol=1e-12)
    e3 = np.array([angle_of(math.sin(d), math.cos(d)) for d in th_r - traj["theta"]])
    np.testing.assert_allclose(traj["e3"], e3, atol=1e-9)
    np.testing.assert_allclose(traj["z1"], traj["v_c"] - traj["v"], atol=1e-12)
    np.testing.assert_allclose(traj["z2"], traj["omega_c"] - traj["omega"], atol=1e-12)
    assert np.max(np.abs(traj["tau_r"])) <= 0.3 and np.max(np.abs(traj["tau_l"])) <= 0.3
    np.testing.assert_array_equal(
        data[0, 1:6], wmr_gym.get_scenario("figure-eight").initial_state()
    )
    assert ref.shape[1] == 7


def test_trajectory_csv_header_is_the_column_table(tmp_path):
    traj = wmr_gym.simulate(wmr_gym.get_scenario("circle", duration=0.01), "pid")
    path = tmp_path / "t.csv"
    traj.to_csv(path)
    header, *rows = path.read_text().splitlines()
    n = len(kernel.TRAJECTORY_COLUMNS)
    assert tuple(header.split(","))[:n] == kernel.TRAJECTORY_COLUMNS == kernel.COLUMN._fields
    assert tuple(header.split(","))[n:] == ("x_r", "y_r", "theta_r", "v_r", "omega_r")
    assert len(rows) == traj.data.shape[0]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, :n], traj.data)
    np.testing.assert_array_equal(data[:, n:], traj.reference_rows())


@pytest.mark.parametrize("controller", ["torque", "pid"])
def test_observation_entries_hold_what_their_names_say(controller):
    env_id = "wmr_gym/WMRTorque-v0" if controller == "torque" else "wmr_gym/WMRGains-v0"
    kwargs = {} if controller == "torque" else {"controller": controller}
    env = gym.make(env_id, scenario="circle", **kwargs)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        assert not (terminated or truncated)
    names = observation_names(controller != "torque")
    assert env.unwrapped.observation_names == names
    assert env.observation_space.shape == (len(names),)
    state, t = env.unwrapped.state, env.unwrapped.time
    ref = wmr_gym.get_scenario("circle").reference(t)
    get = {name: obs[OBS._fields.index(name)] for name in names}
    assert get["v"] == np.float32(state[3]) and get["omega"] == np.float32(state[4])
    assert get["v_r"] == np.float32(ref[3]) and get["omega_r"] == np.float32(ref[4])
    assert get["sin_e3"] == pytest.approx(math.sin(ref[2] - state[2]), abs=1e-6)
    assert get["cos_e3"] == pytest.approx(math.cos(ref[2] - state[2]), abs=1e-6)
    dx, dy = ref[0] - state[0], ref[1] - state[1]
    assert get["e1"] == pytest.approx(math.cos(state[2]) * dx + math.sin(state[2]) * dy, abs=1e-6)
    bounded = env.observation_space.high < np.inf
    assert {n for n, b in zip(names, bounded, strict=True) if b} == {"sin_e3", "cos_e3"}


def test_coefficient_table_holds_the_named_properties():
    p = wmr_gym.RobotParams(mass=1.3, inertia=2e-3, wheel_radius=0.05, track_width=0.4)
    c = p.coefficients()
    assert len(c) == len(COEF) == len(COEFFICIENT_NAMES)
    for name in COEFFICIENT_NAMES:
        assert c[getattr(COEF, name)] == getattr(p, name)


def test_gain_slots_follow_the_records_field_order():
    assert kernel.BACKSTEPPING_GAIN._fields == BacksteppingGains.names()
    assert kernel.PID_GAIN._fields == PIDGains.names()
    assert kernel.MAX_GAINS == max(len(BacksteppingGains.names()), len(PIDGains.names()))


def test_pid_memory_slots_hold_the_integrals_and_last_errors_of_the_recorded_run():
    sc = wmr_gym.get_scenario("paper-origin", duration=0.2)
    gains = PIDGains.paper()
    traj = wmr_gym.simulate(sc, "pid", gains)
    b = build_batch([sc], "pid", gains.to_array()[None, :])
    ms = kernel.new_member_state(b.state0, b.n_steps, 0)
    ms.k1[0] = b.n_steps + 1
    kernel.advance_batch_serial(b.members, ms, b.horizon, b.imperfections)
    memory = ms.memory[0]
    dt = traj.dt
    assert memory[kernel.MEMORY.integral_z1] == pytest.approx(np.sum(traj["z1"]) * dt, rel=1e-12)
    assert memory[kernel.MEMORY.integral_z2] == pytest.approx(np.sum(traj["z2"]) * dt, rel=1e-12)
    assert memory[kernel.MEMORY.previous_z1] == traj["z1"][-1]
    assert memory[kernel.MEMORY.previous_z2] == traj["z2"][-1]
    acc = ms.acc[0]
    assert acc[kernel.ACC.samples] == b.n_steps + 1
    assert acc[kernel.ACC.position_error] == pytest.approx(np.hypot(traj["e1"][-1], traj["e2"][-1]))
    assert acc[kernel.ACC.peak_torque] == traj.metrics["peak_torque"]
    assert acc[kernel.ACC.energy] == traj.metrics["energy"]


def test_fresh_accumulators_start_with_no_unsettled_sample():
    acc = kernel.new_accumulators(3)
    assert acc.shape == (3, len(kernel.ACC))
    assert np.all(acc[:, kernel.ACC.last_unsettled] == -1.0)
    rest = [i for i in range(len(kernel.ACC)) if i != kernel.ACC.last_unsettled]
    assert np.all(acc[:, rest] == 0.0)


# --- the kernel takes named records ------------------------------------------------------------

# Scalar math helpers outside the kernel module keep scalar arguments (they are what makes the
# compiled inner loop fast); everything else compiled takes at most 8 parameters.
SCALAR_HELPERS = {"velocity_command", "backstepping_torques"}


def _compiled_functions():
    """(path, FunctionDef) of every numba-compiled function of the package: decorated ones and
    the loops handed to ``twin_builds``."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        twins = {
            ast.unparse(node.args[0])
            for node in ast.walk(tree)
            if isinstance(node, ast.Call) and ast.unparse(node.func) == "twin_builds"
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                decorators = {ast.unparse(d).split("(")[0] for d in node.decorator_list}
                if decorators & {"jit", "parallel_jit", "vectorize"} or node.name in twins:
                    yield path.relative_to(PACKAGE), node


def test_no_compiled_function_takes_more_than_eight_parameters():
    functions = list(_compiled_functions())
    too_long = [
        f"{path}:{node.name} ({len(node.args.args)})"
        for path, node in functions
        if len(node.args.args) > 8 and node.name not in SCALAR_HELPERS
    ]
    assert {"_advance_all", "_rollout_all", "_decide"} <= {node.name for _, node in functions}
    assert not too_long


def test_batch_loops_are_one_function_compiled_twice():
    for threaded, serial in (
        (kernel.advance_batch, kernel.advance_batch_serial),
        (kernel.rollout_batch, kernel.rollout_batch_serial),
    ):
        assert threaded.py_func.__code__ is serial.py_func.__code__
        assert threaded.targetoptions.get("parallel") and not serial.targetoptions.get("parallel")
        assert threaded.py_func.__qualname__ != serial.py_func.__qualname__  # own cache keys
    assert len(inspect.signature(kernel.advance_batch.py_func).parameters) == 4
