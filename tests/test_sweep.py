"""python -m tune sweep: the spec's checks, the grid, per-cell records, --resume and the outputs
(everything on the local executor; the Dask and Ray executors are in test_executors.py)."""

from __future__ import annotations

import csv
import json

import pytest

from tune.commands import main
from tune.errors import InputError
from tune.search import sweep
from tune.search.loop import run_search
from tune.search.sweep_spec import MAX_CELLS, expand

SMALL = {"optimizer": "random", "scenarios": "paper-origin", "budget": 20, "popsize": 10}


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    return err


def test_the_grid_is_every_combination_in_axis_order_with_the_tune_commands_settings():
    cells = expand({"controller": ["pid", "backstepping"], "seed": [3, 1], **SMALL})
    assert [(c.params["controller"], c.params["seed"]) for c in cells] == [
        ("pid", 3), ("pid", 1), ("backstepping", 3), ("backstepping", 1)
    ]  # fmt: skip
    config = cells[0].config
    assert (config.controller, config.optimizer, config.seed) == ("pid", "random", 3)
    assert config.scenarios == ("paper-origin",) and config.torque_limit == 0.3
    assert (config.budget, config.popsize) == (20, 10)
    assert len({c.key for c in cells}) == 4


def test_defaults_are_the_tune_commands_and_none_means_no_torque_limit():
    (cell,) = expand({"controller": "pid", "torque_limit": "none"})
    c = cell.config
    assert (c.optimizer, c.budget, c.popsize, c.seed) == ("cmaes", 1500, 10, 0)
    assert c.scenarios == ("paper-origin", "paper-offset") and c.torque_limit is None


def test_a_scenario_set_cell_aggregates_over_its_training_variants():
    (cell,) = expand({"controller": "pid", "scenario_set": "realistic", "variants": 3})
    assert cell.config.scenario_set == "realistic" and len(cell.config.tasks()) == 3


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"controler": "pid"}, "unknown key 'controler'; allowed: controller, optimizer"),
        ({"seed": []}, "seed is an empty list"),
        ({"seed": "0"}, "seed must be an integer or a list of them, got '0'"),
        ({"seed": [0, True]}, "seed must be an integer or a list of them, got True"),
        ({"budget": 1.5}, "budget must be an integer or a list of them, got 1.5"),
        ({"torque_limit": -1}, "torque_limit must be finite and > 0 N m, got -1"),
        ({"torque_limit": float("inf")}, "torque_limit must be finite and > 0 N m, got inf"),
        ({"controller": ["pid", "pid"]}, "controller lists 'pid' more than once"),
        ({"controller": "lqr"}, "controller 'lqr' is unknown; allowed: backstepping, pid"),
        ({"optimizer": "adam"}, "optimizer 'adam' is unknown; allowed: cmaes"),
        ({"scenarios": "paper-origin+moon"}, "unknown scenario 'moon'"),
        ({"scenarios": [["circle"]]}, "scenarios must be a string or a list of them"),
        ({"scenario_set": "realistic", "scenarios": "circle"}, "exclude each other"),
        ({"variants": 4}, "variants goes with scenario_set"),
        ({"budget": 5, "controller": "pid"}, "cell (controller pid, optimizer cmaes"),
        ({"seed": list(range(MAX_CELLS + 1))}, f"more than the {MAX_CELLS} a sweep may hold"),
    ],
)
def test_a_bad_spec_is_one_error_naming_the_key_and_value(spec, message):
    with pytest.raises(InputError, match=None) as info:
        expand(spec)
    assert message in str(info.value)


def test_a_bad_spec_file_is_one_line_status_2_writing_nothing(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    out = tmp_path / "out"
    for text, message in [
        (b"seed = [0, 1", "not valid TOML"),
        (b"\xff\xfe", "not UTF-8"),
        (b"popsize = 'big'", "popsize must be an integer"),
    ]:
        spec.write_bytes(text)
        assert main(["sweep", str(spec), "--out", str(out)]) == 2
        assert message in one_line_error(capsys)
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    assert "cannot read the spec" in one_line_error(capsys)
    assert not out.exists()


def write_spec(path, **axes) -> str:
    lines = [f"{k} = {json.dumps(v)}" for k, v in axes.items()]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_each_cell_is_the_search_tune_would_run(tmp_path):
    cells = expand({"controller": "pid", "seed": [0, 1], **SMALL})
    records = sweep.run_sweep(cells, out=tmp_path, progress=False)
    for cell, record in zip(cells, records, strict=True):
        alone = run_search(cell.config, None, progress=False)
        assert record["best_cost"] == alone.state.best_cost
        assert record["best_gains"] == alone.best_gains
        assert record["history"] == json.loads(json.dumps(record["history"]))
        on_disk = json.loads(sweep.cell_path(tmp_path, cell).read_text())
        assert on_disk["best_cost"] == alone.state.best_cost and on_disk["params"] == cell.params


def test_resume_runs_only_the_cells_not_finished_and_ends_as_an_uninterrupted_sweep(
    tmp_path, monkeypatch
):
    cells = expand({"controller": ["pid", "backstepping"], "seed": [0, 1], **SMALL})
    whole = sweep.run_sweep(cells, progress=False)

    def stop_after_two(cell, record):
        if len(list((tmp_path / sweep.CELLS).glob("*.json"))) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(cells, out=tmp_path, progress=False, on_record=stop_after_two)
    assert len(sweep.finished_cells(tmp_path)) == 2
    ran = []
    real = sweep.run_search

    def counting(config, out, **kw):
        ran.append((config.controller, config.seed))
        return real(config, out, **kw)

    monkeypatch.setattr(sweep, "run_search", counting)
    resumed = sweep.run_sweep(cells, out=tmp_path, resume=True, progress=False)
    assert ran == [("backstepping", 0), ("backstepping", 1)]
    for a, b in zip(resumed, whole, strict=True):
        assert a["best_cost"] == b["best_cost"] and a["best_gains"] == b["best_gains"]


def test_a_record_of_other_settings_is_not_taken_as_finished(tmp_path):
    (cell,) = expand({"controller": "pid", **SMALL})
    sweep.run_sweep([cell], out=tmp_path, progress=False)
    path = sweep.cell_path(tmp_path, cell)
    doc = json.loads(path.read_text())
    assert sweep.read_record(tmp_path, cell) == doc
    doc["settings"]["budget"] = 40
    path.write_text(json.dumps(doc))
    assert sweep.read_record(tmp_path, cell) is None
    path.write_text("{")
    assert sweep.read_record(tmp_path, cell) is None


def test_sweep_command_writes_csv_and_markdown_and_resume_skips_finished_cells(
    tmp_path, capsys, monkeypatch
):
    spec = write_spec(tmp_path / "grid.toml", controller="pid", seed=[0, 1, 2], **SMALL)
    out = tmp_path / "out"
    assert main(["sweep", spec, "--out", str(out), "--no-progress"]) == 0
    assert f"written to {out}" in capsys.readouterr().out
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["seed"] for r in rows] == ["0", "1", "2"]
    costs = sorted(float(r["best_cost"]) for r in rows)
    text = (out / "sweep.md").read_text()
    assert f"| 3 | {costs[1]:.4g} | {costs[0]:.4g} | {costs[2]:.4g} |" in text

    assert main(["sweep", spec, "--out", str(out)]) == 2
    assert "continue it with --resume" in one_line_error(capsys)
    monkeypatch.setattr(sweep, "run_search", lambda *a, **k: pytest.fail("a finished cell ran"))
    assert main(["sweep", spec, "--out", str(out), "--resume", "--no-progress"]) == 0
    assert list(csv.DictReader((out / "sweep.csv").open())) == rows


@pytest.mark.parametrize("value", ["spark", "dask=", "local=x", "ray=  "])
def test_a_bad_executor_is_one_line_status_2(tmp_path, capsys, value):
    spec = write_spec(tmp_path / "grid.toml", controller="pid", **SMALL)
    assert main(["sweep", spec, "--executor", value, "--out", str(tmp_path / "o")]) == 2
    assert "--executor must be local, dask[=ADDRESS] or ray[=ADDRESS]" in one_line_error(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("extra, module", [("dask", "distributed"), ("ray", "ray")])
@pytest.mark.parametrize("command", ["sweep", "tune", "bench-optimizers"])
def test_a_missing_extra_says_how_to_install_it(
    tmp_path, capsys, monkeypatch, extra, module, command
):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a)
    )
    spec = write_spec(tmp_path / "grid.toml", controller="pid", **SMALL)
    args = {
        "sweep": ["sweep", spec, "--out", str(tmp_path / "o")],
        "tune": ["tune", "--controller", "pid", "--budget", "20", "--out", str(tmp_path / "o")],
        "bench-optimizers": ["bench-optimizers", "--seeds", "1", "--out", str(tmp_path / "o/b.md")],
    }[command]
    assert main([*args, "--executor", extra]) == 2
    assert f'pip install "wmr-gym[{extra}]"' in one_line_error(capsys)
    assert not (tmp_path / "o").exists()
