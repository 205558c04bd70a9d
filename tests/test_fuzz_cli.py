"""A fuzz test of the command line's argument and file inputs (hypothesis): whatever the options
and whatever bytes a gains file holds, a command either gets to its work or exits with status 2
and one line on stderr, having written nothing; no exception escapes ``main`` (a traceback). The
work itself is replaced by a stub that stops the run, so the test covers validation and stays
fast."""

from __future__ import annotations

import json
import math
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import wmr_gym
from tune.commands import main
from tune.errors import InputError
from tune.files.gains import load_gains_file
from tune.search import loop
from tune.studies import optimizers, reproduce
from tune.studies.perf import kernel as perf
from wmr_gym.controllers import gains_class


class Reached(Exception):
    """The command validated its input and started its work."""


def reached(*args, **kwargs):
    raise Reached


NUMBERS = ["0", "1", "-1", "20", "40", "1e-3", "-1e-3", "1e-12", "5e-324", "1e400", "-0", "nan",
           "inf", "-inf", "Infinity", "0x10", "1_000", "9" * 400, " 3 ", "", "1e-5", "0.003",
           "100000", "100001", "10001", "1.5"]  # fmt: skip
WORDS = ["none", "paper", "design", "pid", "backstepping", "cmaes", "ga", "nsga2", "random",
         "paper-origin", "circle", "moon", "k1", "k1,k2", "kx", "ü", "-", "--", "GAINS", "OUT",
         "OUT/x.md", "/proc/x", "FILE/sub"]  # fmt: skip
OPTIONS = {
    "evaluate": ["--controller", "--gains", "--scenario", "--torque-limit", "--dt",
                 "--save-trajectory", "--json"],
    "tune": ["--controller", "--optimizer", "--scenario", "--torque-limit", "--budget",
             "--popsize", "--seed", "--freeze", "--start", "--out", "--resume", "--overwrite",
             "--json", "--no-progress", "--executor"],
    "bench-optimizers": ["--controller", "--optimizers", "--seeds", "--budget", "--scenario",
                         "--torque-limit", "--out", "--json", "--executor"],
    "perf": ["--json", "--repeats"],
    "reproduce": ["--out"],
}  # fmt: skip
FLAGS = {"--json", "--resume", "--overwrite", "--no-progress"}


def json_values():
    leaves = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(min_value=-(10**400), max_value=10**400),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
    )
    return st.recursive(
        leaves,
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner),
        max_leaves=12,
    )


def gains_documents():
    """Mostly near-valid gains documents, some arbitrary JSON, some arbitrary bytes."""
    names = st.sampled_from(["k1", "k2", "k3", "k4", "k5", "kp1", "ki1", "kd1", "kp2", "ki2",
                             "kd2", "kx"])  # fmt: skip
    number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**400)))
    near = st.fixed_dictionaries(
        {
            "controller": st.sampled_from(["pid", "backstepping", "lqr"]),
            "gains": st.dictionaries(names, number | json_values(), max_size=11),
        }
    )
    full = st.sampled_from(["pid", "backstepping"]).flatmap(
        lambda c: st.fixed_dictionaries(
            {
                "controller": st.just(c),
                "gains": st.fixed_dictionaries({n: number for n in gains_class(c).names()}),
            }
        )
    )
    as_bytes = st.sampled_from(["utf-8", "utf-8", "utf-16", "latin-1"])
    encoded = st.tuples(full | near | json_values(), as_bytes).map(
        lambda t: json.dumps(t[0]).encode(t[1], errors="replace")
    )
    return encoded | st.binary(max_size=64) | st.text(string.printable, max_size=30).map(str.encode)


PATHS = ["OUT", "OUT/x.md", "OUT/sub/t.csv", "", "/proc/x", "FILE", "FILE/sub", "."]
VALUES = {
    "--controller": ["pid", "backstepping", "lqr"],
    "--gains": ["GAINS", "GAINS", "GAINS", "paper", "design"],
    "--start": ["GAINS", "GAINS", "paper", "design"],
    "--scenario": ["paper-origin", "circle", "moon"],
    "--optimizer": ["cmaes", "ga", "nsga2", "random", "pso"],
    "--optimizers": ["cmaes,ga", "random", "", "pso", "cmaes,,nsga2"],
    "--freeze": ["k1", "k1,k2", "kx", "", "k1,k2,k3,k4,k5", "k1,k2,k3,k4"],
    "--out": PATHS,
    "--save-trajectory": PATHS,
}


@st.composite
def command_lines(draw):
    """Mostly well-formed command lines with bad values here and there."""
    command = draw(st.sampled_from(sorted(OPTIONS)))
    args = [command]
    if command in ("evaluate", "tune") and draw(st.integers(0, 9)):
        args += ["--controller", draw(st.sampled_from(["pid", "backstepping"]))]
    if command == "evaluate" and draw(st.booleans()):
        args += ["--gains", "GAINS"]
    for _ in range(draw(st.integers(0, 5))):
        option = draw(st.sampled_from(OPTIONS[command]))
        args.append(option)
        if option in FLAGS:
            continue
        if draw(st.integers(0, 4)):
            args.append(draw(st.sampled_from(VALUES.get(option, NUMBERS))))
        else:
            args.append(draw(st.sampled_from(NUMBERS + WORDS) | st.text(max_size=6)))
    return args


@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(args=command_lines(), gains=gains_documents())
def test_any_command_line_is_handled_or_one_line_status_2_writing_nothing(
    tmp_path_factory, capsys, args, gains
):
    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "gains.json").write_bytes(gains)
    (tmp / "FILE").write_text("a file")
    substitutes = {"GAINS": str(tmp / "gains.json"), "OUT": str(tmp / "out")}
    args = [substitutes.get(a, a.replace("OUT/", f"{tmp}/out/").replace("FILE/", f"{tmp}/FILE/"))
            for a in args]  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp)
        # where the work is (the commands import it when they run, after their checks)
        for module, name in [(loop, "run_search"), (optimizers, "compare"),
                             (wmr_gym, "simulate"), (perf, "measure_kernel"),
                             (reproduce, "run_reproduction")]:  # fmt: skip
            mp.setattr(module, name, reached)
        capsys.readouterr()
        try:
            status = main(args)
        except Reached:
            return
    captured = capsys.readouterr()
    assert status == 2, (args, captured)
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("error: "), captured.err
    assert "Traceback" not in captured.err
    assert sorted(p.name for p in tmp.iterdir()) == ["FILE", "gains.json"], args


@settings(max_examples=400, deadline=None)
@given(data=gains_documents(), controller=st.sampled_from(["pid", "backstepping"]))
def test_any_gains_file_loads_finite_gains_or_is_one_line_cli_error(
    tmp_path_factory, data, controller
):
    path = tmp_path_factory.mktemp("gains") / "g.json"
    path.write_bytes(data)
    try:
        gains = load_gains_file(path, controller)
    except InputError as exc:
        message = str(exc)
        assert "\n" not in message and repr(str(path)) in message
        assert message.startswith(("gains file ", "cannot read gains file "))
    else:
        assert all(math.isfinite(v) for v in gains.to_dict().values())
        assert json.loads(data)["controller"] == controller
