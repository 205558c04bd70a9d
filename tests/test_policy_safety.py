"""Loading a trained policy unpickles nothing (tune.rl.policy): a model.zip whose ``data`` holds
a pickle that runs code (SB3's own loader runs it) evaluates as the clean model does, without
running it; a ``policy.pth`` that is not a plain state dict, a damaged zip and an edited
``policy.json`` are refused with one line and exit status 2."""

from __future__ import annotations

import base64
import io
import json
import os
import pathlib
import pickle
import shlex
import shutil
import warnings
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

from tune import commands as cli  # noqa: E402
from tune.errors import InputError  # noqa: E402
from tune.rl.policy import load_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "rl"
LISTED = json.loads((RESULTS / "metrics.json").read_text())["rows"]
# keys SB3 knows (a schedule, the policy's arguments, a space) and one it does not
SERIALIZED_KEYS = ("learning_rate", "policy_kwargs", "observation_space", "lr_schedule", "x_y_z")


class Touch:
    """Unpickled, it creates ``marker``: by ``Path.touch`` or by a shell command."""

    def __init__(self, marker: Path, shell: bool = False):
        self.marker, self.shell = marker, shell

    def __reduce__(self):
        if self.shell:
            return (os.system, (f"touch {shlex.quote(str(self.marker))}",))
        return (pathlib.Path.touch, (self.marker,))


def copy_model(mode: str, folder: Path) -> Path:
    """A copy of the committed ``mode`` policy (model.zip and policy.json) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("model.zip", "policy.json"):
        shutil.copy(RESULTS / mode / name, folder / name)
    return folder / "model.zip"


def rewrite_zip(model: Path, replace: dict[str, bytes], drop: tuple[str, ...] = ()) -> None:
    """Rewrite the zip ``model`` with the entries ``replace`` (new or replaced) and without
    those of ``drop``."""
    with zipfile.ZipFile(model) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    entries.update(replace)
    with zipfile.ZipFile(model, "w") as archive:
        for name, raw in entries.items():
            if name not in drop:
                archive.writestr(name, raw)


def poisoned_data(model: Path, key: str, payload: bytes) -> bytes:
    """The zip's ``data`` JSON with ``payload`` (a pickle) as the ``":serialized:"`` value of
    ``key``, the entry's plain-JSON fields kept (SB3 writes them beside every pickle)."""
    with zipfile.ZipFile(model) as archive:
        data = json.loads(archive.read("data"))
    entry = dict(data.get(key) or {":type:": "<class 'object'>"})
    entry[":serialized:"] = base64.b64encode(payload).decode()
    data[key] = entry
    return json.dumps(data, indent=4).encode()


def run_evaluate(argv: list[str], capsys) -> tuple[int, str, str]:
    """``python -m tune`` of ``argv``: its status, stdout and stderr; a warning, which Python
    would print to stderr too, fails the test."""
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = cli.main(argv)
    assert [str(w.message) for w in caught] == []
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def evaluate_json(model: Path, capsys) -> dict:
    status, out, _ = run_evaluate(["rl", "evaluate", str(model), "--json"], capsys)
    assert status == 0
    return json.loads(out)["metrics"]


def refused(model: Path, capsys) -> str:
    """The one line ``rl evaluate`` prints for ``model``, which must exit 2."""
    status, out, err = run_evaluate(["rl", "evaluate", str(model)], capsys)
    assert status == 2 and out == ""
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def test_the_payloads_run_code_when_unpickled_and_sb3s_loader_runs_them(tmp_path):
    """The attack of the other tests is live: SB3's ``load_from_zip_file`` runs it."""
    from stable_baselines3.common.save_util import load_from_zip_file

    for shell in (False, True):
        marker = tmp_path / f"unpickled-{shell}"
        pickle.loads(pickle.dumps(Touch(marker, shell)))
        assert marker.exists()
    model = copy_model("torque", tmp_path / "evil")
    marker = tmp_path / "sb3"
    rewrite_zip(model, {"data": poisoned_data(model, "learning_rate", pickle.dumps(Touch(marker)))})
    load_from_zip_file(model, device="cpu")
    assert marker.exists()


def test_the_clean_committed_model_evaluates_to_its_listed_metrics(tmp_path, capsys):
    model = copy_model("torque", tmp_path / "clean")
    metrics = evaluate_json(model, capsys)
    listed = LISTED["torque policy"]["scenarios"]["paper-origin"]
    assert metrics.keys() == listed.keys()
    for name, value in listed.items():
        assert metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name


@pytest.mark.parametrize("shell", [False, True], ids=["touch", "os.system"])
@pytest.mark.parametrize("key", SERIALIZED_KEYS)
def test_a_pickle_in_the_data_is_never_run_and_the_model_scores_as_the_clean_one(
    key, shell, tmp_path, capsys
):
    clean = evaluate_json(copy_model("torque", tmp_path / "clean"), capsys)
    model = copy_model("torque", tmp_path / "evil")
    marker = tmp_path / "marker"
    rewrite_zip(model, {"data": poisoned_data(model, key, pickle.dumps(Touch(marker, shell)))})
    assert evaluate_json(model, capsys) == clean
    assert not marker.exists()
    load_policy(model)
    assert not marker.exists()


def test_every_serialized_entry_poisoned_at_once_is_never_run(tmp_path, capsys):
    model = copy_model("gains", tmp_path / "evil")
    marker = tmp_path / "marker"
    with zipfile.ZipFile(model) as archive:
        data = json.loads(archive.read("data"))
    payload = base64.b64encode(pickle.dumps(Touch(marker))).decode()
    poisoned = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    assert {"policy_class", "policy_kwargs", "lr_schedule", "_last_obs"} <= set(poisoned)
    for key in poisoned:
        data[key][":serialized:"] = payload
    rewrite_zip(model, {"data": json.dumps(data).encode()})
    listed = LISTED["gains policy"]["scenarios"]["paper-origin"]
    metrics = evaluate_json(model, capsys)
    for name, value in listed.items():
        assert metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name
    assert not marker.exists()


def _torch_file(obj) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


@pytest.mark.parametrize("form", ["pickle", "torch.save"])
def test_a_policy_pth_that_is_not_a_plain_state_dict_is_refused_unrun(form, tmp_path, capsys):
    model = copy_model("torque", tmp_path / "evil")
    marker = tmp_path / "marker"
    evil = Touch(marker)
    raw = pickle.dumps(evil) if form == "pickle" else _torch_file(evil)
    rewrite_zip(model, {"policy.pth": raw})
    err = refused(model, capsys)
    assert str(model) in err and "policy.pth is not a plain state dict" in err
    assert "weights_only` set to `False" not in err  # torch's advice, not for this file
    if form == "torch.save":
        assert "Unsupported global" in err
    assert not marker.exists()
    with pytest.raises(InputError, match="weights-only loading refused it"):
        load_policy(model)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ([torch.zeros(3)], "not a state dict (names to tensors)"),
        ({"w": torch.tensor([1.0, float("nan")])}, "non-finite weights: w"),
        ({"mlp_extractor.policy_net.0.weight": torch.zeros(256, 15)}, "Missing key(s)"),
    ],
    ids=["a list", "nan", "another network"],
)
def test_weights_that_are_not_the_networks_are_refused(weights, message, tmp_path, capsys):
    model = copy_model("torque", tmp_path / "m")
    rewrite_zip(model, {"policy.pth": _torch_file(weights)})
    err = refused(model, capsys)
    assert str(model) in err and message in err


def test_the_gains_policys_weights_in_the_torque_model_are_refused(tmp_path, capsys):
    model = copy_model("torque", tmp_path / "m")
    with zipfile.ZipFile(RESULTS / "gains" / "model.zip") as archive:
        gains_weights = archive.read("policy.pth")
    rewrite_zip(model, {"policy.pth": gains_weights})
    err = refused(model, capsys)
    assert "is not the weights of the network its policy.json describes" in err
    assert "size mismatch" in err


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("no policy.pth", "has no 'policy.pth' entry"),
        ("no data", "has no 'data' entry"),
        ("not a zip", "is not a zip file"),
        ("bad JSON", "its data entry is not valid JSON"),
        ("NaN in data", "its data entry is not valid JSON: ValueError: NaN"),
        ("data not an object", "its data entry is not a JSON object"),
        ("no policy_kwargs", "its data has no policy_kwargs object"),
    ],
)
def test_a_damaged_zip_is_refused_with_one_line(damage, message, tmp_path, capsys):
    model = copy_model("torque", tmp_path / "m")
    if damage == "no policy.pth":
        rewrite_zip(model, {}, drop=("policy.pth",))
    elif damage == "no data":
        rewrite_zip(model, {}, drop=("data",))
    elif damage == "not a zip":
        model.write_text("a model\n")
    elif damage == "bad JSON":
        rewrite_zip(model, {"data": b'{"policy_kwargs": {'})
    elif damage == "NaN in data":
        rewrite_zip(model, {"data": b'{"gamma": NaN}'})
    elif damage == "data not an object":
        rewrite_zip(model, {"data": b"[1, 2]"})
    else:
        with zipfile.ZipFile(model) as archive:
            data = json.loads(archive.read("data"))
        del data["policy_kwargs"]
        rewrite_zip(model, {"data": json.dumps(data).encode()})
    err = refused(model, capsys)
    assert f"MODEL.zip {str(model)!r}" in err and message in err, err


def test_a_network_recorded_otherwise_in_the_data_is_refused(tmp_path, capsys):
    """Same weights' names and shapes, another activation: the data's plain-JSON record of the
    network must be the one policy.json builds."""
    model = copy_model("torque", tmp_path / "m")
    with zipfile.ZipFile(model) as archive:
        data = json.loads(archive.read("data"))
    data["policy_kwargs"]["activation_fn"] = "<class 'torch.nn.modules.activation.Tanh'>"
    rewrite_zip(model, {"data": json.dumps(data).encode()})
    err = refused(model, capsys)
    assert "activation_fn" in err and "ReLU" in err and "Tanh" in err


def edit_policy(model: Path, edit) -> None:
    """Apply ``edit`` (a function of the document) to the policy.json beside ``model``."""
    path = model.parent / "policy.json"
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc, indent=2))


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(doc):
        for key in keys[:-1]:
            doc = doc[key]
        doc[keys[-1]] = value

    return edit


def _shorten(*keys):
    def edit(doc):
        for key in keys[:-1]:
            doc = doc[key]
        doc[keys[-1]] = doc[keys[-1]][:-1]

    return edit


def _negative_variance(doc):
    doc["normalization"]["var"][3] = -0.5


def _torque_controller_changed(doc):
    doc["controller"] = doc["env_kwargs"]["controller"] = "backstepping"


def _gains_controller(name):
    def edit(doc):
        doc["controller"] = doc["env_kwargs"]["controller"] = name

    return edit


def _pop(key):
    return lambda doc: doc.pop(key)


POLICY_EDITS = [
    ("gains", _shorten("action_map", "centre"), "action_map centre has 4 entries, the policy's 5"),
    ("gains", _set("action_map", "scale", 0), "action_map scale must be > 0"),
    ("gains", _set("action_map", {"kind": "cubic"}), "is not that of a gains-mode policy"),
    ("torque", _set("action_map", None), "is not that of a torque-mode policy"),
    ("torque", _set("eval_kwargs", "torque_limit", -1), "torque_limit [N m] must be > 0, got -1"),
    ("torque", _set("eval_kwargs", "torque_limit", "0.3"), "must be a finite number"),
    ("torque", _set("eval_kwargs", [0.3]), "eval_kwargs must be an object, got [0.3]"),
    ("torque", _set("eval_kwargs", "dt", 0.001), "eval_kwargs has the unknown key dt"),
    ("torque", _set("eval_kwargs", "robot", {"params": {}}), "eval_kwargs robot:"),
    ("gains", _set("eval_kwargs", "torque_limit", None), None),  # no limit: a gains policy's
    ("torque", _set("eval_kwargs", "torque_limit", None), "torque_limit [N m] must be a finite"),
    ("torque", _set("controller", "backstepping"), "is not the training env's 'torque'"),
    ("torque", _torque_controller_changed, "a torque-mode policy's controller is 'torque'"),
    ("gains", _set("controller", "pid"), "not the training env's 'backstepping'"),
    ("gains", _gains_controller("nope"), "unknown controller 'nope'"),
    ("gains", _gains_controller("torque"), "a gains-mode policy's controller is a gains"),
    ("torque", _set("env", "gains"), "a gains-mode policy's controller is a gains controller"),
    ("torque", _set("algo", "a2c"), "algo must be one of ppo, sac, td3, got 'a2c'"),
    ("torque", _shorten("normalization", "mean"), "normalization mean has 14 entries"),
    ("torque", _negative_variance, "normalization var has a negative entry"),
    ("torque", _set("normalization", "clip", 0), "normalization clip must be > 0"),
    ("torque", _set("normalization", "mean", 2, True), "must be a finite number, got True"),
    ("torque", _set("normalization", "extra", 1), "normalization has the unknown key extra"),
    ("torque", _set("features", "period", -0.01), "features period [s] must be > 0"),
    ("torque", _set("features", "names", "e3"), "features names must be a list of names"),
    ("torque", _set("features", "names", ["e3", "v_error"]), "subsequence"),
    ("torque", _set("features", "kind", "other"), "unknown observation features"),
    ("gains", _set("features", "drop", ["z3"]), "dropped entries must be among"),
    ("torque", _pop("eval_kwargs"), "lacks 'eval_kwargs'"),
    ("torque", _set("overrides", "device", "cuda"), "overrides has the unknown key device"),
    ("torque", _set("overrides", "n_steps", -5), "build no ppo model"),
    (
        "torque",
        _set("overrides", "policy_kwargs", {"activation": "Module"}),
        "activation must be one of ReLU, Tanh, got 'Module'",
    ),
    (
        "torque",
        _set("overrides", "policy_kwargs", {"activation_fn": "os.system"}),
        "name classes (activation_fn)",
    ),
    (
        "torque",
        _set("overrides", "policy_kwargs", {"activation": "ReLU", "net_arch": [64, 64]}),
        "policy_kwargs net_arch",
    ),
]


@pytest.mark.parametrize(("mode", "edit", "message"), POLICY_EDITS)
def test_an_edited_policy_json_is_refused_with_one_line(mode, edit, message, tmp_path, capsys):
    model = copy_model(mode, tmp_path / "m")
    edit_policy(model, edit)
    if message is None:  # a valid edit: the model still loads
        load_policy(model)
        return
    err = refused(model, capsys)
    assert message in err, err
    assert "policy.json" in err or "model.zip" in err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('"wall_time_s": NaN,', "NaN is not a number JSON holds"),
        ('"wall_time_s": -Infinity,', "-Infinity is not a number JSON holds"),
        ('"wall_time_s": 1e999,', "1e999 is beyond the range of a float"),
    ],
)
def test_a_non_finite_number_anywhere_in_policy_json_is_refused(text, message, tmp_path, capsys):
    model = copy_model("torque", tmp_path / "m")
    path = model.parent / "policy.json"
    original = path.read_text()
    start = original.index('"wall_time_s"')
    end = original.index("\n", start)
    path.write_text(original[:start] + text + original[end:])
    err = refused(model, capsys)
    assert f"{str(path)!r} is not valid JSON" in err and message in err, err
