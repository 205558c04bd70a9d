"""Analytic reference trajectories: derivatives, the unicycle property and closed-form values."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from wmr_gym import (
    BacksteppingGains,
    CircleReference,
    FigureEightReference,
    LineReference,
    PIDGains,
    Reference,
    Scenario,
    SinusoidReference,
    get_scenario,
    kernel,
    rollout,
    rollout_many,
    simulate,
)
from wmr_gym.simulation import build_batch

# Columns of Reference.__call__.
X, Y, THETA, V, OMEGA, V_DOT, OMEGA_DOT = range(7)

REFERENCES = {
    "line": LineReference(heading=0.7, speed=1.3, start=(0.5, -1.0)),
    "line-backwards-heading": LineReference(heading=-2.5, speed=0.4),
    "circle-ccw": CircleReference(radius=2.0, speed=1.0, center=(1.0, -0.5), phase=0.3),
    "circle-cw": CircleReference(radius=1.5, speed=-0.8, phase=2.0),
    "figure-eight": FigureEightReference(amplitude_x=3.0, amplitude_y=1.5, period=20.0),
    "figure-eight-fast": FigureEightReference(amplitude_x=1.0, amplitude_y=2.0, period=6.0),
    "sinusoid": SinusoidReference(forward_speed=1.0, amplitude=1.0, period=10.0),
    "sinusoid-steep": SinusoidReference(forward_speed=0.5, amplitude=2.0, period=3.0),
}

TIMES = np.linspace(0.0, 12.0, 97)
H = 1e-5  # central-difference step [s]: truncation ~H^2, round-off ~1e-16 / H


def central_difference(ref, column, times, h=H):
    ahead, behind = ref(times + h), ref(times - h)
    delta = ahead[:, column] - behind[:, column]
    if column == THETA:  # theta_r is wrapped to (-pi, pi]: difference it on the circle
        delta = np.angle(np.exp(1j * delta))
    return delta / (2.0 * h)


@pytest.fixture(params=sorted(REFERENCES), ids=sorted(REFERENCES))
def ref(request):
    return REFERENCES[request.param]


def test_reference_position_moves_as_a_unicycle_along_its_heading(ref):
    table = ref(TIMES)
    x_dot = central_difference(ref, X, TIMES)
    y_dot = central_difference(ref, Y, TIMES)
    np.testing.assert_allclose(x_dot, table[:, V] * np.cos(table[:, THETA]), atol=1e-7)
    np.testing.assert_allclose(y_dot, table[:, V] * np.sin(table[:, THETA]), atol=1e-7)
    assert np.all(table[:, V] > 0)


def test_reference_heading_rate_is_omega_r(ref):
    table = ref(TIMES)
    np.testing.assert_allclose(central_difference(ref, THETA, TIMES), table[:, OMEGA], atol=1e-7)


def test_reference_speed_and_yaw_rate_derivatives_match_finite_differences(ref):
    table = ref(TIMES)
    np.testing.assert_allclose(central_difference(ref, V, TIMES), table[:, V_DOT], atol=1e-6)
    np.testing.assert_allclose(
        central_difference(ref, OMEGA, TIMES), table[:, OMEGA_DOT], atol=1e-6
    )


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_reference_heading_is_wrapped_to_half_open_pi_interval(name):
    theta = REFERENCES[name](np.linspace(0.0, 40.0, 2001))[:, THETA]
    assert np.all(theta > -math.pi) and np.all(theta <= math.pi)


def test_reference_heading_along_minus_x_is_plus_pi_not_minus_pi():
    assert LineReference(heading=-math.pi)(0.0)[THETA] == math.pi
    assert FigureEightReference()(7.5)[THETA] == math.pi


def test_scalar_call_equals_the_matching_row_of_a_vector_call(ref):
    table = ref(TIMES)
    for i in (0, 13, 96):
        row = ref(float(TIMES[i]))
        assert row.shape == (7,)
        np.testing.assert_array_equal(row, table[i])


def test_line_reference_is_the_straight_line_at_constant_speed():
    heading, speed, start = 0.7, 1.3, (0.5, -1.0)
    table = LineReference(heading=heading, speed=speed, start=start)(TIMES)
    np.testing.assert_allclose(table[:, X], start[0] + speed * math.cos(heading) * TIMES)
    np.testing.assert_allclose(table[:, Y], start[1] + speed * math.sin(heading) * TIMES)
    np.testing.assert_allclose(table[:, THETA], heading)
    np.testing.assert_allclose(table[:, V], speed)
    np.testing.assert_array_equal(table[:, [OMEGA, V_DOT, OMEGA_DOT]], 0.0)


def test_paper_line_reference_is_45_degrees_at_1_4_m_per_s_from_the_origin():
    row = LineReference()(2.0)
    np.testing.assert_allclose(row[[X, Y]], 1.4 * 2.0 / math.sqrt(2.0))
    assert row[THETA] == pytest.approx(math.pi / 4)
    assert row[V] == pytest.approx(1.4)


@pytest.mark.parametrize("speed", [1.0, -0.8])
def test_circle_reference_stays_on_its_circle_at_constant_speed_and_turn_rate(speed):
    radius, center = 1.5, (1.0, -0.5)
    table = CircleReference(radius=radius, speed=speed, center=center, phase=0.3)(TIMES)
    distance = np.hypot(table[:, X] - center[0], table[:, Y] - center[1])
    np.testing.assert_allclose(distance, radius, rtol=1e-12)
    np.testing.assert_allclose(table[:, V], abs(speed), rtol=1e-12)
    np.testing.assert_allclose(table[:, OMEGA], speed / radius, rtol=1e-12)
    np.testing.assert_allclose(table[:, [V_DOT, OMEGA_DOT]], 0.0, atol=1e-12)
    start = CircleReference(radius=radius, speed=speed, center=center, phase=0.3)(0.0)
    np.testing.assert_allclose(
        start[[X, Y]], [center[0] + radius * math.cos(0.3), center[1] + radius * math.sin(0.3)]
    )


def test_figure_eight_is_a_periodic_one_to_two_lissajous_curve():
    ax, ay, period = 3.0, 1.5, 20.0
    ref = FigureEightReference(amplitude_x=ax, amplitude_y=ay, period=period, center=(0.2, 0.1))
    table = ref(TIMES)
    w = 2 * math.pi / period
    np.testing.assert_allclose(table[:, X], 0.2 + ax * np.sin(w * TIMES), atol=1e-12)
    np.testing.assert_allclose(table[:, Y], 0.1 + ay * np.sin(2 * w * TIMES), atol=1e-12)
    later = ref(TIMES + period)
    others = [X, Y, V, OMEGA, V_DOT, OMEGA_DOT]
    np.testing.assert_allclose(later[:, others], table[:, others], atol=1e-9)
    # the heading on the circle: theta_r near +-pi may come out on either side of the cut
    np.testing.assert_allclose(
        np.exp(1j * later[:, THETA]), np.exp(1j * table[:, THETA]), atol=1e-9
    )


def test_sinusoid_advances_along_x_and_oscillates_in_y():
    vx, amplitude, period = 0.5, 2.0, 3.0
    table = SinusoidReference(forward_speed=vx, amplitude=amplitude, period=period)(TIMES)
    w = 2 * math.pi / period
    np.testing.assert_allclose(table[:, X], vx * TIMES, atol=1e-12)
    np.testing.assert_allclose(table[:, Y], amplitude * np.sin(w * TIMES), atol=1e-12)
    np.testing.assert_allclose(table[:, V], np.hypot(vx, amplitude * w * np.cos(w * TIMES)))


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: LineReference(speed=0.0), r"^speed must be finite and > 0, got 0\.0$"),
        (lambda: LineReference(speed=-1.0), r"^speed must be .*, got -1\.0$"),
        (lambda: CircleReference(radius=-2.0), r"^radius must be .*, got -2\.0$"),
        (lambda: CircleReference(speed=0.0), r"^abs_speed must be .*, got 0\.0$"),
        (lambda: FigureEightReference(period=float("nan")), r"^period must be .*, got nan$"),
        (lambda: SinusoidReference(amplitude=0.0), r"^amplitude must be .*, got 0\.0$"),
    ],
)
def test_invalid_reference_parameters_raise_value_error_naming_them(build, message):
    with pytest.raises(ValueError, match=message):
        build()


@dataclass(frozen=True)
class KindlessReference(Reference):
    """A user-defined reference that never set ``kind`` (the base class's -1)."""

    def params(self) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0, 0.5, 1.0])


@dataclass(frozen=True)
class MisnumberedReference(KindlessReference):
    """A reference whose ``kind`` is no kind the kernel knows."""

    kind = 17


@pytest.mark.parametrize("reference", [KindlessReference(), MisnumberedReference()])
@pytest.mark.parametrize(
    "run",
    [
        lambda sc: simulate(sc, "backstepping"),
        lambda sc: rollout(sc, "pid", PIDGains.paper().to_array()),
        lambda sc: rollout_many([get_scenario("circle", duration=0.1), sc], "backstepping",
                                BacksteppingGains.paper().to_array()),
    ],
    ids=["simulate", "rollout", "rollout_many"],
)  # fmt: skip
def test_a_reference_of_unknown_kind_is_rejected_naming_the_reference(run, reference):
    """Before issue 7 the kernel silently integrated any unknown kind as a sinusoid."""
    name = type(reference).__name__
    with pytest.raises(ValueError, match=rf"unknown reference kind {reference.kind} of {name}"):
        run(Scenario("unknown-kind", reference, (0.0, 0.0, 0.0), duration=0.1))
    with pytest.raises(ValueError, match=rf"unknown reference kind .* of {name}"):
        reference(0.0)


@pytest.mark.parametrize("field", ["ref_kind", "controller"])
def test_the_compiled_kernel_reports_an_unknown_kind_as_divergence(field):
    """Below the Python checks, an unknown reference or controller kind gives NaN, which the
    kernel flags as diverged with finite metrics, instead of falling through to another kind."""
    sc = get_scenario("circle", duration=0.1)
    b = build_batch([sc], "pid", PIDGains.paper().to_array()[None, :])
    bad = {"ref_kind": np.array([17], dtype=np.int64), "controller": 17}[field]
    members = b.members._replace(**{field: bad})
    out = kernel.RolloutOutput(
        np.empty((1, kernel.N_METRICS)), np.zeros(1, np.int64), np.empty((0, 0, kernel.N_COLUMNS))
    )
    kernel.rollout_batch_serial(members, b.state0, b.horizon, out, None)
    assert out.metrics[0, kernel.METRIC.diverged] == 1.0
    assert np.all(np.isfinite(out.metrics))
    assert out.samples[0] == 0
