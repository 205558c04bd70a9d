"""Every file read back is checked like user input, and every library entry point refuses values
it cannot use: the strict JSON reader, sweep cell records and checkpoints on ``--resume``, deep
TOML specs, a sweep cell over tune's work cap, non-finite reference parameters, bound ratios,
non-real gains, out-of-range env seeds and metrics that are not a mapping."""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
import warnings

import numpy as np
import pytest

import wmr_gym
from tune.commands import build_parser, main
from tune.commands.tune import config_from_args
from tune.errors import InputError
from tune.files.records import NotJSON, parse_json, read_json
from tune.search import sweep
from tune.search.checkpoint import CHECKPOINT, load_checkpoint, read_records, records_bytes
from tune.search.settings import SearchConfig
from tune.search.sweep_spec import expand, load_spec
from tune.studies.main_job import ratios
from wmr_gym import CircleReference, FigureEightReference, LineReference, SinusoidReference
from wmr_gym.controllers import gains_class
from wmr_gym.cost import risk_cost
from wmr_gym.envs import WMREnv
from wmr_gym.envs.vector_env import WMRVectorEnv
from wmr_gym.validation import SEED_MAX

SMALL = {"optimizer": "random", "scenarios": "paper-origin", "budget": 20, "popsize": 10}


def one_line_error(capsys) -> str:
    """The command's stderr: one ``error:`` line, no traceback; stdout empty."""
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    return err


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


# --- the strict JSON reader ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"a": -Infinity}', "doc: a is -Infinity, not a finite number"),
        ('{"a": [1, {"b": NaN}]}', "doc: a[1].b is NaN, not a finite number"),
        ('{"a": -1e400}', "doc: a is -1e400, beyond a float's range"),
        ('{"a": 2.5e308}', "doc: a is 2.5e308, beyond a float's range"),
        ('{"a": -' + "9" * 400 + "}", "doc: a is an integer of 400 digits, beyond a float's range"),
        (
            '{"a": ' + "1" * 5000 + "}",
            "doc: a is an integer of 5000 digits, beyond a float's range",
        ),
        ('{"a": ' + nested(3000) + "}", "doc is nested too deeply to be read"),
    ],
)
def test_the_strict_reader_refuses_what_json_loads_takes(text, message):
    """json.loads takes each of these but the deep one (RecursionError) and the 5000 digits
    (ValueError: Python's limit on int digits): never the one line of bad input."""
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        parse_json(text, "doc")


def test_the_strict_reader_returns_what_json_loads_does_for_good_documents():
    text = '{"a": [1, -2.5, 1e308, -1.7e308, true, null, "NaN"], "b": {"c": 0}}'
    assert parse_json(text, "doc") == json.loads(text)
    deep = nested(900)  # deep, but within what json.loads parses: the walk keeps its own stack
    assert parse_json(deep, "doc") == json.loads(deep)


def test_the_strict_reader_tells_a_syntax_error_and_a_file_that_is_not_utf8(tmp_path):
    with pytest.raises(NotJSON, match=r"^doc is not valid JSON \(Expecting"):
        parse_json("[1,", "doc")
    path = tmp_path / "r.json"
    path.write_bytes(b'{"a": "\xff"}')
    with pytest.raises(NotJSON, match="is not UTF-8 text"):
        read_json(path, "record", 1000)
    path.write_text('{"a": 1}')
    with pytest.raises(InputError, match="is larger than 3 bytes"):
        read_json(path, "record", 3)
    assert read_json(path, "record", 1000) == {"a": 1}


# --- sweep cell records on --resume ----------------------------------------------------------------


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    """A finished one-cell sweep's spec and output folder (copied by each test)."""
    root = tmp_path_factory.mktemp("sweep")
    spec = root / "grid.toml"
    spec.write_text(
        "".join(f"{k} = {json.dumps(v)}\n" for k, v in SMALL.items()) + 'controller = "pid"\n'
    )
    out = root / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 0
    return spec, out


def resumed_with(tmp_path, finished_sweep, capsys, change) -> str:
    """Resume a copy of the finished sweep whose one cell record ``change(text) -> text`` altered:
    exit status 2, one line naming the file; the folder left as it was. The line's message."""
    spec, done = finished_sweep
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "sweep.csv").unlink()
    (out / "sweep.md").unlink()
    (record,) = sorted((out / sweep.CELLS).glob("*.json"))
    record.write_text(change(record.read_text()))
    before = sorted(p.name for p in out.rglob("*"))
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress", "--json"]) == 2
    err = one_line_error(capsys)
    assert f"sweep record {str(record)!r}" in err
    assert sorted(p.name for p in out.rglob("*")) == before  # no sweep.csv, no sweep.md
    return err


def set_field(key: str, value_text: str):
    """A change setting the record's top-level ``key`` to the JSON text ``value_text`` (None:
    removing it)."""

    def change(text: str) -> str:
        doc = json.loads(text)
        doc[key] = "@@"
        if value_text is None:
            del doc[key]
        return json.dumps(doc).replace('"@@"', value_text or "")

    return change


def set_gain(name: str, value: object):
    def change(text: str) -> str:
        doc = json.loads(text)
        doc["best_gains"][name] = value
        return json.dumps(doc)

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (set_field("best_cost", "-Infinity"), "best_cost is -Infinity, not a finite number"),
        (set_field("best_cost", "-1e999"), "best_cost is -1e999, beyond a float's range"),
        (set_field("best_cost", "[3.5]"), "best_cost must be a finite number >= 0, got a list"),
        (set_field("hand_tuned_cost", "-2.0"), "hand_tuned_cost must be a finite number >= 0"),
        (set_field("seconds", '"fast"'), "seconds must be a finite number >= 0, got 'fast'"),
        (set_field("hand_tuned_cost", None), "hand_tuned_cost is missing"),
        (set_field("generations", "true"), "generations must be a whole number in [1, 2]"),
        (set_field("evaluations", "21"), "evaluations must be a whole number in [1, 20], got 21"),
        (set_field("best_gains", "[1, 2]"), "best_gains must map the pid gains to numbers"),
        (set_field("summary", nested(3000)), "is nested too deeply to be read"),
        (set_field("history", '[{"best_cost": NaN}]'), "history[0].best_cost is NaN"),
        (set_gain("kp1", -3.0), "best_gains.kp1 = -3.0 is outside the search box"),
        (set_gain("kp1", "3"), "best_gains.kp1 must be a finite number, got '3'"),
        (set_gain("zz", 1.0), "best_gains has an unknown gain 'zz'"),
    ],
)
def test_a_bad_cell_record_is_refused_on_one_line_before_anything_is_written(
    tmp_path, finished_sweep, capsys, change, message
):
    assert message in resumed_with(tmp_path, finished_sweep, capsys, change)


def test_a_good_record_resumes_and_a_file_that_is_not_json_reruns_its_cell(
    tmp_path, finished_sweep, capsys
):
    spec, done = finished_sweep
    out = tmp_path / "out"
    shutil.copytree(done, out)

    def rows(folder) -> list[dict]:  # but the wall time, which a rerun changes
        return [
            {k: v for k, v in r.items() if k != "seconds"}
            for r in csv.DictReader((folder / "sweep.csv").open())
        ]

    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"]) == 0
    assert (out / "sweep.csv").read_text() == (done / "sweep.csv").read_text()
    (record,) = (out / sweep.CELLS).glob("*.json")
    record.write_text('{"version": 1, "best_cost": ')  # cut short: not a record, run again
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"]) == 0
    assert rows(out) == rows(done)
    assert json.loads(record.read_text())["best_cost"] == float(rows(done)[0]["best_cost"])
    capsys.readouterr()


# --- checkpoints -------------------------------------------------------------------------------

ARGS = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--no-progress"]


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("good")
    assert main([*ARGS, "--budget", "20", "--out", str(out)]) == 0
    return (out / CHECKPOINT).read_bytes()


def best_record(data: bytes) -> int:
    """The record of the best candidate's scores: the latest that holds them."""
    records = read_records(data)
    return max(k for k, r in enumerate(records) if "best_gains" in r)


def entries(data: bytes, record: int = 1) -> dict:
    """The arrays of the checkpoint's record ``record`` (1: the first generation's)."""
    return read_records(data)[record]


def resigned(data: bytes, meta_bytes: bytes | None = None, record: int = 1, **arrays) -> bytes:
    """The checkpoint with entries (and the meta bytes) of record ``record`` replaced and the
    checksums made right."""
    records = read_records(data)
    records[record].update(arrays)
    if meta_bytes is not None:
        records[record]["meta"] = np.frombuffer(meta_bytes, np.uint8)
    return records_bytes(records)


def refused(tmp_path, capsys, data: bytes, message: str) -> None:
    """Resuming from ``data`` is one InputError line naming the file and ``message``, on the
    command line exit status 2, and nothing is written."""
    out = tmp_path / "run"
    out.mkdir(parents=True)
    path = out / CHECKPOINT
    path.write_bytes(data)
    args = [*ARGS, "--budget", "20", "--out", str(out), "--resume"]
    with pytest.raises(InputError) as info:
        load_checkpoint(out, config_from_args(build_parser().parse_args(args)))
    assert str(info.value).startswith(f"--resume: {str(path)!r}") and message in str(info.value)
    assert "\n" not in str(info.value)
    capsys.readouterr()
    assert main(args) == 2
    assert message in one_line_error(capsys)
    assert [p.name for p in out.iterdir()] == [CHECKPOINT] and path.read_bytes() == data


def meta_text(data: bytes, record: int = -1) -> str:
    return entries(data, record)["meta"].tobytes().decode()


@pytest.mark.parametrize(
    ("field", "literal", "message"),
    [
        ("elapsed_s", "-Infinity", "meta: elapsed_s is -Infinity, not a finite number"),
        ("elapsed_s", "-1e400", "meta: elapsed_s is -1e400, beyond a float's range"),
        ("history", nested(3000), "meta is nested too deeply to be read"),
    ],
)
def test_a_resigned_meta_with_values_json_cannot_hold_is_refused(
    tmp_path, capsys, good_checkpoint, field, literal, message
):
    meta = json.loads(meta_text(good_checkpoint))
    meta[field] = "@@"
    text = json.dumps(meta).replace('"@@"', literal)
    refused(tmp_path, capsys, resigned(good_checkpoint, text.encode(), record=-1), message)


def test_resigned_best_gains_outside_the_box_or_negative_are_refused(
    tmp_path, capsys, good_checkpoint
):
    k = best_record(good_checkpoint)
    best = entries(good_checkpoint, k)["best_gains"]
    box = SearchConfig(controller="backstepping").box_record()
    name = next(iter(box))
    high = box[name][1]
    above = best.copy()
    above[0, 0] = high * 10
    refused(
        tmp_path / "a",
        capsys,
        resigned(good_checkpoint, record=k, best_gains=above),
        "outside the search box",
    )
    negative = best.copy()
    negative[0, 0] = -best[0, 0]
    refused(
        tmp_path / "b",
        capsys,
        resigned(good_checkpoint, record=k, best_gains=negative),
        f"holds a bad best_gains: {name} = {-float(best[0, 0])!r} is outside the search box",
    )
    nudged = best * (1 + 1e-6)  # inside the box, but not what the best candidate gives
    refused(
        tmp_path / "c",
        capsys,
        resigned(good_checkpoint, record=k, best_gains=nudged),
        "not the gains of the best candidate told",
    )
    nan = best.copy()
    nan[0, -1] = np.nan
    refused(
        tmp_path / "d", capsys, resigned(good_checkpoint, record=k, best_gains=nan), "non-finite"
    )


def test_resigned_costs_below_zero_and_candidates_outside_the_cube_are_refused(
    tmp_path, capsys, good_checkpoint
):
    arrays = entries(good_checkpoint)
    cost = arrays["told_cost"].copy()
    cost[3] = -1.0
    refused(
        tmp_path / "a",
        capsys,
        resigned(good_checkpoint, told_cost=cost),
        "holds a bad told_cost: values must be >= 0, found -1.0",
    )
    x = arrays["told_x"].copy()
    x[0, 0] = 1.5
    refused(
        tmp_path / "b",
        capsys,
        resigned(good_checkpoint, told_x=x),
        "holds a bad told_x: values must be in [-1, 1], found 1.5",
    )
    k = best_record(good_checkpoint)
    scenario_cost = -entries(good_checkpoint, k)["best_scenario_cost"]
    refused(
        tmp_path / "c",
        capsys,
        resigned(good_checkpoint, record=k, best_scenario_cost=scenario_cost),
        "holds a bad best_scenario_cost",
    )


def test_gains_at_the_box_edges_pass_the_box_check():
    """denormalize(+-1) lands a few ulps off the edges: the tolerance takes them."""
    from tune.search.checkpoint import gains_problem

    for controller in ("pid", "backstepping"):
        bounds = {"k1": (1e-7, 3e9)} if controller == "backstepping" else None
        config = SearchConfig(controller=controller, bounds=bounds)
        cls = gains_class(controller)
        box = np.array(list(config.box_record().values()))
        for edge in (-1.0, 1.0):
            gains = cls.denormalize(np.full(len(box), edge), box)
            values = dict(zip(cls.names(), map(float, gains), strict=True))
            values.update({n: config.start[n] for n in config.freeze})
            assert gains_problem(config, values) is None


# --- sweep specs: nesting and tune's work caps ----------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "seed = " + nested(3000) + "\n",
        "controller = " + "{a = " * 2000 + "1" + "}" * 2000 + "\n",
    ],
)
def test_a_spec_nested_thousands_deep_is_one_line(tmp_path, capsys, text):
    spec = tmp_path / "deep.toml"
    spec.write_text(text)
    with pytest.raises(InputError, match="the spec is nested too deeply to be read"):
        load_spec(spec)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "nested too deeply" in one_line_error(capsys)
    assert not (tmp_path / "o").exists()


def test_a_long_bad_value_is_shown_cut_short(tmp_path):
    spec = tmp_path / "long.toml"
    spec.write_text("seed = [" + nested(100) + "]\n")
    with pytest.raises(InputError) as info:
        load_spec(spec)
    assert "seed must be an integer or a list of them, got [[[[" in str(info.value)
    assert len(str(info.value)) < 200


@pytest.mark.parametrize(
    ("axes", "runs"),
    [
        ({"optimizer": "ga"}, "100000 x popsize 20 is 2000000 runs per generation"),
        ({"popsize": 11}, "100000 x popsize 11 is 1100000 runs per generation"),
    ],
)
def test_a_robust_cell_over_tunes_generation_cap_is_refused_before_drawing_variants(
    tmp_path, capsys, monkeypatch, axes, runs
):
    monkeypatch.setattr(SearchConfig, "tasks", lambda self: pytest.fail("variants drawn"))
    spec = {"controller": "pid", "scenario_set": "realistic", "variants": 100000, **axes}
    with pytest.raises(InputError, match=re.escape(f"variants {runs}; at most 1000000")):
        expand(spec)
    path = tmp_path / "big.toml"
    path.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in spec.items()))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    assert runs in one_line_error(capsys)


# --- references -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: LineReference(heading=-math.inf), r"^heading must be a finite number, got -inf$"),
        (lambda: LineReference(heading="north"), r"^heading must be a real number, got 'north'$"),
        (lambda: LineReference(start=(0.0, "1")), r"^start must be 2 finite numbers"),
        (lambda: LineReference(start=(1.0, 2.0, 3.0)), r"^start must be 2 finite numbers"),
        (lambda: CircleReference(phase=-math.inf), r"^phase must be a finite number, got -inf$"),
        (lambda: CircleReference(speed=math.nan), r"^speed must be a finite number, got nan$"),
        (lambda: CircleReference(center=[0.0, math.inf]), r"^center must be 2 finite numbers"),
        (lambda: FigureEightReference(center=(0.0, math.nan)), r"^center must be 2 finite"),
        (lambda: SinusoidReference(start=(-math.inf, 0.0)), r"^start must be 2 finite numbers"),
        (lambda: CircleReference(radius=1e-300, speed=1e300), r"parameter rate is inf"),
        (lambda: SinusoidReference(period=1e-320), r"parameter rate is inf"),
    ],
)
def test_a_reference_refuses_non_finite_fields(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_finite_references_keep_their_parameters():
    line = LineReference(heading=0.3, speed=2.0, start=(1, -2))
    assert line.params().tolist() == [1.0, -2.0, 2.0 * math.cos(0.3), 2.0 * math.sin(0.3)]
    assert np.isfinite(CircleReference(center=(np.float32(1.5), 0), phase=-7.0)(1.0)).all()


# --- bound ratios -----------------------------------------------------------------------------


@pytest.mark.parametrize("bound", [0, 0.0, -1.5, math.nan, math.inf, "1", None, True])
def test_a_bound_that_is_not_positive_and_finite_gives_no_ratio(bound):
    metrics = {"cost": 2.0, "settling_time_tracking": 3.0}
    doc = {"minimum_cost": bound, "minimum_time_band": bound}
    assert ratios(metrics, doc) == {"track_ratio": None, "cost_ratio": None}
    assert ratios(metrics, {"minimum_cost": 4.0, "minimum_time_band": 1.5}) == {
        "track_ratio": 2.0,
        "cost_ratio": 0.5,
    }
    assert (
        ratios(
            {"cost": 2.0, "settling_time_tracking": None},
            {"minimum_cost": 4.0, "minimum_time_band": 1.5},
        )["track_ratio"]
        is None
    )


# --- rollout_many's gains -------------------------------------------------------------------------


def paper_row(controller: str = "pid") -> list:
    return list(gains_class(controller).paper().to_array())


@pytest.mark.parametrize(
    ("gains", "message"),
    [
        (
            [[*paper_row()[:-1], 2.0 + 1e-9j]],
            r"^gains\[0, 8\] must be a real number, got \(2\+1e-09j\)$",
        ),
        (np.array([paper_row()], dtype=complex), r"^gains\[0, 0\] must be a real number"),
        (
            [paper_row(), [*paper_row()[:3], "7", *paper_row()[4:]]],
            r"^gains\[1, 3\] must be a real number, got '7'$",
        ),
        (np.ones((2, 9), dtype=bool), r"^gains\[0, 0\] must be a real number, got True$"),
        ([[*paper_row()[:-1], None]], r"^gains\[0, 8\] must be a real number, got None$"),
        ("1.0", r"^gains must be a real number, got '1.0'$"),
    ],
)
def test_rollout_many_refuses_gains_that_are_not_real_numbers(gains, message):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning on the way
        with pytest.raises(ValueError, match=message):
            wmr_gym.rollout_many(["paper-origin"], "pid", gains)


def test_rollout_many_takes_integer_and_mixed_number_gains():
    row = paper_row()
    mixed = [[np.float32(row[0]), *row[1:-1], int(row[-1])]]
    a = wmr_gym.rollout_many(["paper-origin"], "pid", np.array(mixed, dtype=object))
    b = wmr_gym.rollout_many(["paper-origin"], "pid", np.array(mixed, dtype=float))
    assert a["energy"].tolist() == b["energy"].tolist()


# --- env seeds ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [-7, SEED_MAX + 1, np.int64(-1), 2.0, True])
def test_a_seed_out_of_range_is_a_value_error_naming_it(seed):
    with pytest.raises(ValueError, match=rf"^seed must be an integer in \[0, {SEED_MAX}\], got"):
        WMREnv().reset(seed=seed)
    with pytest.raises(ValueError, match=rf"^seed must be an integer in \[0, {SEED_MAX}\]"):
        WMRVectorEnv(num_envs=2).reset(seed=seed)


def test_vector_seeds_are_checked_one_by_one_and_numpy_integers_are_seeds():
    envs = WMRVectorEnv(num_envs=2)
    with pytest.raises(
        ValueError, match=rf"^seed\[1\] must be an integer in \[0, {SEED_MAX}\], got -3$"
    ):
        envs.reset(seed=[4, -3])
    with pytest.raises(ValueError, match="or a sequence of 2 of them"):
        envs.reset(seed=[4])
    obs, _ = envs.reset(seed=np.array([4, 5], dtype=np.uint32))
    np.testing.assert_array_equal(obs, envs.reset(seed=[4, 5])[0])
    env = WMREnv()
    np.testing.assert_array_equal(
        env.reset(seed=np.uint32(SEED_MAX))[0], env.reset(seed=SEED_MAX)[0]
    )


# --- risk_cost's metrics -------------------------------------------------------------------------


def test_risk_cost_says_metrics_must_be_a_mapping_of_metric_arrays():
    with pytest.raises(TypeError, match="metrics must be a mapping of metric name to array"):
        risk_cost(np.zeros((2, 4)), risk="cvar:0.5")
    with pytest.raises(TypeError, match="got list"):
        risk_cost([{"energy": 1.0}])
    with pytest.raises(ValueError, match="metrics lack itae_heading, diverged"):
        risk_cost({"itae_position": np.zeros((1, 2)), "energy": np.zeros((1, 2))})
    scalars = {"itae_position": 1.0, "itae_heading": 0.0, "energy": 0.0, "diverged": False}
    with pytest.raises(ValueError, match=r"arrays over the scenarios \(shape \(\.\.\., S\)\)"):
        risk_cost(scalars, risk="cvar:0.5")
