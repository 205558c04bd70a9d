"""A trained SB3 model as a predictor of :func:`wmr_gym.policies.run_policy`, with what it was
trained with: the observation features it was given (torque mode, :mod:`tune.rl.features`), the
observation normalisation and the map from its action to the env's action. All are plain data,
saved as ``policy.json`` beside ``model.zip`` (SB3's ``VecNormalize.save`` would pickle them).

Loading (:func:`policy_from_files`) unpickles nothing, of ours or of the zip's. SB3's own
``load`` passes every ``":serialized:"`` entry of a model.zip's ``data`` to ``cloudpickle.loads``,
so a model.zip that a user receives could run any code. Here the network is built from the
project's own description of it: ``policy.json``'s algorithm, mode, controller and overrides over
:data:`tune.rl.config.HYPERPARAMETERS`, the constructor arguments
:func:`tune.rl.algos.make_model` trained it with, for the spaces of the env it was trained on.
Its weights are the zip's ``policy.pth``, read by ``torch.load(weights_only=True)`` (tensors and
plain containers only), and the zip's ``data`` is parsed as JSON only, to check that the network
it describes in plain JSON is the one built. The other entries (the optimiser's state, SB3's
version) are not read. Every field of ``policy.json`` that loading or evaluation uses is checked
where it is read, so an edited file is refused with one line naming it. No command trains from a
saved model.zip, so nothing in the project calls SB3's ``load``.
"""

from __future__ import annotations

import inspect
import io
import json
import math
import os
import warnings
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from wmr_gym.controllers import gains_class
from wmr_gym.envs.observation import observation_space
from wmr_gym.robot_file import Robot

from ..errors import InputError
from .config import ALGOS, ENVS
from .features import ReferenceRates, features_from_dict

POLICY_FILE = "policy.json"
POLICY_FORMAT = 1
# The env settings a policy is evaluated with, what tune.rl.config.eval_kwargs keeps of the
# training env's (the controller is policy.json's own field, the scenario the caller's).
EVAL_KEYS = ("torque_limit", "robot")
# Activations by torch.nn name that the deterministic evaluation computes (tune.rl.forward);
# a name is all policy.json may give, so that it cannot make the loader call anything else.
ACTIVATIONS = ("ReLU", "Tanh")
# What shapes the policy's action but not its weights' names and shapes, which the strict
# load_state_dict checks: the zip's data must record these as policy.json builds them.
NETWORK_KEYS = ("net_arch", "activation_fn", "squash_output")
# Constructor arguments that policy.json's overrides may not set: the loader sets these, and the
# others name objects that plain JSON cannot hold.
NOT_OVERRIDES = (
    "self",
    "policy",
    "env",
    "device",
    "verbose",
    "seed",
    "tensorboard_log",
    "_init_setup_model",
    "action_noise",
    "rollout_buffer_class",
    "replay_buffer_class",
)
TORQUE_ACTIONS = 2  # torque mode's action: the two wheel torques (tau_R, tau_L)
# At most this many bytes of an entry of model.zip are decompressed, and a larger entry is
# refused: the committed policy.pth files are 0.6 MB, and a zip's stated sizes can lie (a zip
# bomb's do).
MAX_ENTRY_BYTES = 64 * 2**20


@dataclass(frozen=True)
class ObsNormalization:
    """SB3's ``VecNormalize`` observation map, ``clip((obs - mean) / sqrt(var + epsilon))``."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        scaled = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean.tolist(),
            "var": self.var.tolist(),
            "clip": self.clip,
            "epsilon": self.epsilon,
        }

    @classmethod
    def from_dict(cls, doc: Any, size: int | None = None) -> ObsNormalization:
        """The map of a :meth:`to_dict` record whose mean and variance have ``size`` entries (the
        policy's observation, when given); ValueError naming a missing, unknown or bad field: the
        variances must be >= 0, the clip and epsilon > 0, every number finite."""
        _fields("normalization", doc, ("mean", "var", "clip", "epsilon"))
        mean = _vector("normalization mean", doc["mean"], size)
        var = _vector("normalization var", doc["var"], mean.size)
        if np.any(var < 0):
            raise ValueError(f"normalization var has a negative entry (a variance): {var.tolist()}")
        clip = _positive("normalization clip", doc["clip"])
        return cls(mean, var, clip, _positive("normalization epsilon", doc["epsilon"]))


@dataclass(frozen=True)
class GainsMap:
    """Gains scheduling around a centre: the policy's action a in [-1, 1]^k becomes the env's
    gains action ``centre + scale * a`` (normalised log-gain coordinates, ``Gains.denormalize``),
    so a = 0 is the controller with the centre's gains."""

    centre: np.ndarray
    scale: float

    def __call__(self, action: np.ndarray) -> np.ndarray:
        return self.centre + self.scale * np.clip(np.asarray(action, dtype=np.float64), -1, 1)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "gains", "centre": self.centre.tolist(), "scale": self.scale}


@dataclass(frozen=True)
class CubicTorques:
    """Torque mode: the policy's action a in [-1, 1]^2 becomes the env's torque action a^3, the
    full torque range with a resolution near zero that holding a speed or a curve needs (the
    wheels accelerate the robot by 62 m/s^2 and its yaw by 4300 rad/s^2 at 0.3 N m)."""

    def __call__(self, action: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(action, dtype=np.float64), -1, 1) ** 3

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "cubic"}


def action_map_from_dict(doc: Any, size: int | None = None) -> GainsMap | CubicTorques | None:
    """The action map a ``policy.json`` describes (None: the identity); a gains map's centre
    must have ``size`` entries (the env's action, when given) and its scale be > 0. ValueError
    naming a missing, unknown or bad field."""
    if doc is None:
        return None
    kind = doc.get("kind") if isinstance(doc, dict) else None
    if kind == "cubic":
        _fields("action_map", doc, ("kind",))
        return CubicTorques()
    if kind == "gains":
        _fields("action_map", doc, ("kind", "centre", "scale"))
        centre = _vector("action_map centre", doc["centre"], size)
        return GainsMap(centre, _positive("action_map scale", doc["scale"]))
    raise ValueError(f"unknown action map {_short(doc)}")


class SB3Policy:
    """An SB3 model's deterministic action for an env observation: the observation extended by
    the features it was trained with (if any; ``episode_start`` must then mark each episode's
    first observation, as :func:`~wmr_gym.policies.run_policy` and SB3's ``evaluate_policy``
    do), normalised as in training, the model's deterministic action (SB3's
    ``predict(deterministic=True)``, computed by :class:`~tune.rl.forward.DeterministicActor` so
    that it is the same on every machine), and the action map it was trained with, if any. The
    weights are read when it is built."""

    def __init__(
        self,
        model: Any,
        normalization: ObsNormalization | None = None,
        action_map: Any = None,
        features: ReferenceRates | None = None,
        actor: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        from .forward import DeterministicActor

        self.model = model
        self.normalization = normalization
        self.action_map = action_map
        self.features = features
        # the model's actor, or any map from (normalised) observations, one or a batch (B, n),
        # to their actions, one or (B, k)
        self.actor = DeterministicActor.from_model(model) if actor is None else actor

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if not deterministic:
            raise ValueError("SB3Policy gives the deterministic action only (deterministic=True)")
        obs = observation
        if self.features is not None:
            single = np.ndim(observation) == 1
            batch = np.atleast_2d(observation)
            starts = np.zeros(len(batch), dtype=bool) if episode_start is None else episode_start
            obs = self.features(batch, starts)
            obs = obs[0] if single else obs
        obs = obs if self.normalization is None else self.normalization(obs)
        action = self.actor(np.asarray(obs))  # one observation, or a batch of one per row
        if self.action_map is not None:
            action = self.action_map(action)
        return action, state


def policy_text(doc: dict[str, Any]) -> str:
    """The text of ``policy.json``; ValueError or TypeError for a value JSON cannot hold (a
    non-finite number, an object), before anything is written."""
    return json.dumps({"format": POLICY_FORMAT, **doc}, indent=2, allow_nan=False) + "\n"


# --- checks of plain data ------------------------------------------------------------------------


def strict_json(text: str) -> Any:
    """``json.loads`` of ``text`` refusing NaN, Infinity and numbers beyond float range (which
    Python's parser would read as inf): ValueError."""
    return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON holds")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond the range of a float")
    return value


def _fields(what: str, doc: Any, required: tuple[str, ...], optional: tuple[str, ...] = ()):
    """ValueError unless ``doc`` is a JSON object with the ``required`` keys and no keys but
    those and the ``optional`` ones."""
    if not isinstance(doc, dict):
        raise ValueError(f"{what} must be an object, got {_short(doc)}")
    missing = [key for key in required if key not in doc]
    if missing:
        raise ValueError(f"{what} lacks {', '.join(missing)}")
    unknown = sorted(set(doc) - set(required) - set(optional))
    if unknown:
        allowed = ", ".join((*required, *optional))
        raise ValueError(f"{what} has the unknown key {', '.join(unknown)}; allowed: {allowed}")


def _number(what: str, value: Any) -> float:
    """``value`` as a float; ValueError unless it is a finite int or float (not a bool)."""
    try:
        number = float(value) if isinstance(value, (int, float)) else None
    except OverflowError:  # an int beyond float range
        number = None
    if isinstance(value, bool) or number is None or not math.isfinite(number):
        raise ValueError(f"{what} must be a finite number, got {_short(value)}")
    return number


def _positive(what: str, value: Any) -> float:
    number = _number(what, value)
    if number <= 0:
        raise ValueError(f"{what} must be > 0, got {value!r}")
    return number


def _vector(what: str, value: Any, size: int | None) -> np.ndarray:
    """``value``, a non-empty list of finite numbers (of ``size`` when given), as float64."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"{what} must be a non-empty list of numbers, got {_short(value)}")
    numbers = np.array([_number(what, v) for v in value])
    if size is not None and numbers.size != size:
        raise ValueError(f"{what} has {numbers.size} entries, the policy's {size}")
    return numbers


def _strings(what: str, value: Any) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{what} must be a list of names, got {_short(value)}")
    return value


def _short(value: Any) -> str:
    """``repr(value)`` cut to 100 characters, so that a message stays one readable line."""
    text = repr(value)
    return text if len(text) <= 100 else text[:97] + "..."


def _one_line(exc: BaseException) -> str:
    """An exception as one line of at most 200 characters, its type first."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"


# --- policy.json ---------------------------------------------------------------------------------


def read_policy_file(model_path: str | os.PathLike) -> dict[str, Any]:
    """The ``policy.json`` beside ``model_path``, parsed strictly (no NaN or Infinity anywhere)
    with its algorithm, mode and evaluation settings checked; ValueError naming the file and
    what is wrong."""
    path = Path(model_path).parent / POLICY_FILE
    where = repr(os.fspath(path))
    try:
        doc = strict_json(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{where} is missing (written by 'rl train')") from None
    except OSError as exc:
        raise ValueError(f"{where} cannot be read: {exc.strerror or exc}") from None
    except ValueError as exc:  # not UTF-8, not JSON, or a NaN or Infinity
        raise ValueError(f"{where} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != POLICY_FORMAT:
        raise ValueError(f"{where} is not a policy file of format {POLICY_FORMAT}")
    for key in ("algo", "env", "controller", "eval_kwargs"):
        if key not in doc:
            raise ValueError(f"{where} lacks {key!r}")
    try:
        _one_of("algo", doc["algo"], ALGOS)
        _one_of("env", doc["env"], ENVS)
        check_eval_kwargs(doc["eval_kwargs"], doc["env"])
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    return doc


def _one_of(what: str, value: Any, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{what} must be one of {', '.join(allowed)}, got {_short(value)}")


def check_eval_kwargs(kwargs: Any, env: str) -> None:
    """ValueError unless ``kwargs`` holds only :data:`EVAL_KEYS`: a torque limit [N m] > 0
    (or null, no limit, in gains mode; torque mode scales its action by it) and a robot record
    (:meth:`wmr_gym.robot_file.Robot.to_dict`)."""
    _fields("eval_kwargs", kwargs, (), EVAL_KEYS)
    limit = kwargs.get("torque_limit")
    if "torque_limit" in kwargs and not (limit is None and env == "gains"):
        _positive("eval_kwargs torque_limit [N m]", limit)
    if "robot" in kwargs:
        try:
            Robot.from_dict(kwargs["robot"])
        except (TypeError, ValueError) as exc:  # RobotParams' own checks raise either
            raise ValueError(f"eval_kwargs robot: {' '.join(str(exc).split())[:200]}") from None


@dataclass(frozen=True)
class PolicySpec:
    """What ``policy.json`` says the policy is, checked: its observation features, the spaces
    of its observation and action (the training stack's), its normalisation and action map, and
    the overrides of the hyperparameters it was trained with."""

    features: ReferenceRates | None
    observation_space: spaces.Box
    action_space: spaces.Box
    normalization: ObsNormalization | None
    action_map: GainsMap | CubicTorques | None
    overrides: dict[str, Any]


def policy_spec(doc: dict[str, Any]) -> PolicySpec:
    """The :class:`PolicySpec` of a :func:`read_policy_file` document; ValueError naming the
    field that is wrong (a controller of the other mode, a centre of another length than the
    controller's gains, a normalisation of another length than the observation, ...)."""
    k = action_size(doc)
    features = _features(doc.get("features"))
    obs_space = policy_observation_space(doc["env"] == "gains", features)
    action_map = action_map_from_dict(doc.get("action_map"), k)
    expected = {"torque": CubicTorques, "gains": GainsMap}[doc["env"]]
    if not isinstance(action_map, expected):
        raise ValueError(
            f"action_map {_short(doc.get('action_map'))} is not that of a {doc['env']}-mode policy"
        )
    norm = doc.get("normalization")
    return PolicySpec(
        features,
        obs_space,
        spaces.Box(-1.0, 1.0, (k,), dtype=np.float32),  # the env's (MappedActions keeps it)
        None if norm is None else ObsNormalization.from_dict(norm, obs_space.shape[0]),
        action_map,
        check_overrides(doc["algo"], doc.get("overrides")),
    )


def action_size(doc: dict[str, Any]) -> int:
    """The size of the env's action for ``doc``'s mode and controller; ValueError if the
    controller is not one of that mode or differs from the training env's."""
    env, controller = doc["env"], doc["controller"]
    trained = doc.get("env_kwargs")
    if isinstance(trained, dict) and trained.get("controller", controller) != controller:
        theirs = _short(trained["controller"])
        raise ValueError(f"controller {_short(controller)} is not the training env's {theirs}")
    if env == "torque":
        if controller != "torque":
            got = _short(controller)
            raise ValueError(f"a torque-mode policy's controller is 'torque', got {got}")
        return TORQUE_ACTIONS
    if controller == "torque":
        raise ValueError("a gains-mode policy's controller is a gains controller, got 'torque'")
    return len(gains_class(controller).names())  # ValueError naming the allowed ones


def _features(doc: Any) -> ReferenceRates | None:
    """The observation features of ``policy.json``'s ``features`` (None: none), checked."""
    if doc is None:
        return None
    _fields("features", doc, ("kind", "names", "period"), ("fine_scale", "drop"))
    _strings("features names", doc["names"])
    _strings("features drop", doc.get("drop", []))
    _positive("features period [s]", doc["period"])
    if "fine_scale" in doc:
        _positive("features fine_scale [m]", doc["fine_scale"])
    return features_from_dict(doc)  # ValueError for another kind or names


def policy_observation_space(gains_mode: bool, features: ReferenceRates | None) -> spaces.Box:
    """The policy's observation space: the env's, extended by ``features`` as the training
    stack's :class:`~tune.rl.wrappers.ExtendedObservations` extends it."""
    space = observation_space(gains_mode)
    if features is None:
        return space
    from .wrappers import extended_space

    return extended_space(space, features)


# --- model.zip -----------------------------------------------------------------------------------


def read_model_zip(model_path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``data`` JSON object and the ``policy.pth`` state dict (names to tensors) of the SB3
    zip ``model_path``, neither unpickled: ``data`` is parsed as strict JSON, its
    ``":serialized:"`` entries left as text, and ``policy.pth`` read by ``torch.load`` with
    ``weights_only=True``. ValueError naming the file and what is wrong."""
    where = f"MODEL.zip {os.fspath(model_path)!r}"
    try:
        with zipfile.ZipFile(model_path) as archive:
            data, weights = _entry(archive, "data"), _entry(archive, "policy.pth")
    except zipfile.BadZipFile as exc:
        raise ValueError(f"{where} is not a zip file, or a damaged one: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    except Exception as exc:  # noqa: BLE001  (a damaged entry: zlib.error, EOFError, ...)
        raise ValueError(f"{where} cannot be read as a zip file: {_one_line(exc)}") from None
    try:
        return _model_data(data), _state_dict(weights)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _entry(archive: zipfile.ZipFile, name: str) -> bytes:
    """The bytes of the entry ``name``, at most :data:`MAX_ENTRY_BYTES` of them read."""
    try:
        info = archive.getinfo(name)
    except KeyError:
        raise ValueError(f"it has no {name!r} entry (every SB3 model.zip has one)") from None
    with archive.open(info) as entry:
        raw = entry.read(MAX_ENTRY_BYTES + 1)
    if len(raw) > MAX_ENTRY_BYTES:
        raise ValueError(f"its {name!r} entry is larger than {MAX_ENTRY_BYTES} bytes")
    return raw


def _model_data(raw: bytes) -> dict[str, Any]:
    try:
        data = strict_json(raw.decode("utf-8"))
    except ValueError as exc:  # not UTF-8, not JSON, or a NaN or Infinity
        raise ValueError(f"its data entry is not valid JSON: {_one_line(exc)}") from None
    if not isinstance(data, dict):
        raise ValueError("its data entry is not a JSON object")
    return data


def _state_dict(raw: bytes) -> dict[str, Any]:
    """``policy.pth``'s state dict, of finite tensors; ValueError for anything else."""
    import torch

    try:
        with warnings.catch_warnings():
            # torch warns of a pickle protocol it may not read, then reads or refuses the file:
            # the refusal is the one line to show
            warnings.simplefilter("ignore")
            state = torch.load(io.BytesIO(raw), weights_only=True, map_location="cpu")
    except Exception as exc:  # noqa: BLE001  (the weights-only unpickler refuses anything else
        # with UnpicklingError; a damaged file raises RuntimeError, EOFError, ...)
        raise ValueError(
            f"its policy.pth is not a plain state dict of tensors (weights-only loading "
            f"refused it: {_unpickler_reason(exc)})"
        ) from None
    if not (
        isinstance(state, Mapping)
        and state
        and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items())
    ):
        raise ValueError("its policy.pth is not a state dict (names to tensors)")
    bad = [name for name, tensor in state.items() if not bool(torch.isfinite(tensor).all())]
    if bad:
        raise ValueError(f"its policy.pth holds non-finite weights: {', '.join(bad[:3])}")
    return dict(state)


def _unpickler_reason(exc: BaseException) -> str:
    """The reason of a weights-only refusal in one line: torch's message around it advises
    loading the file with ``weights_only=False``, which is what must not be done here."""
    _, found, reason = str(exc).partition("WeightsUnpickler error:")
    if not found:
        return _one_line(exc)
    reason = reason.strip().split("\n\n")[0].split(". Please use")[0]
    return f"{type(exc).__name__}: {' '.join(reason.split())[:200]}"


class _Spaces(gymnasium.Env):
    """An env of only an observation and an action space: what an SB3 constructor needs to
    build a policy for them. The loaded model is only evaluated, so it is never reset or
    stepped."""

    def __init__(self, observation: spaces.Box, action: spaces.Box):
        self.observation_space = observation
        self.action_space = action

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        raise NotImplementedError("a loaded policy is evaluated through wmr_gym, not trained")

    def step(self, action):
        raise NotImplementedError("a loaded policy is evaluated through wmr_gym, not trained")


def build_model(doc: dict[str, Any], spec: PolicySpec) -> Any:
    """The SB3 model of ``doc``'s algorithm built as :func:`tune.rl.algos.make_model` built it
    for training (:data:`tune.rl.config.HYPERPARAMETERS` updated by ``doc``'s overrides), for
    ``spec``'s spaces, with fresh weights; ValueError if the overrides build none."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from .algos import algo_class, constructor_kwargs

    cls = algo_class(doc["algo"])
    try:
        kwargs = constructor_kwargs(doc["algo"], spec.action_space.shape[0], spec.overrides)
        if issubclass(cls, OffPolicyAlgorithm):
            kwargs["buffer_size"] = 1  # the replay buffer is training's: no 300 000 transitions
        env = _Spaces(spec.observation_space, spec.action_space)
        with warnings.catch_warnings():
            # about buffer and batch sizes, which concern training; this model never trains
            warnings.simplefilter("ignore")
            return cls("MlpPolicy", env, device="cpu", verbose=0, **kwargs)
    except Exception as exc:  # noqa: BLE001  (SB3's constructors assert or raise anything)
        what = f"the algo and overrides of its policy.json build no {doc['algo']} model"
        raise ValueError(f"{what}: {_one_line(exc)}") from None


def check_overrides(algo: str, overrides: Any) -> dict[str, Any]:
    """``policy.json``'s overrides of ``algo``'s hyperparameters (None: none), checked: its
    constructor's arguments given as plain data, the activation by one of the names
    :data:`ACTIVATIONS`; ValueError naming the bad one."""
    from .algos import algo_class

    overrides = {} if overrides is None else overrides
    parameters = inspect.signature(algo_class(algo).__init__).parameters
    allowed = set(parameters) - set(NOT_OVERRIDES)
    _fields("overrides", overrides, (), (*sorted(allowed), "noise"))
    policy_kwargs = overrides.get("policy_kwargs", {})
    if not isinstance(policy_kwargs, dict):
        raise ValueError(f"overrides policy_kwargs must be an object, got {_short(policy_kwargs)}")
    named = [key for key in policy_kwargs if key.endswith(("_fn", "_class"))]
    if named:
        raise ValueError(
            f"overrides policy_kwargs name classes ({', '.join(named)}); plain data only"
        )
    activation = policy_kwargs.get("activation")
    if "activation" in policy_kwargs and activation not in ACTIVATIONS:
        raise ValueError(
            f"overrides policy_kwargs activation must be one of {', '.join(ACTIVATIONS)}, "
            f"got {_short(activation)}"
        )
    return overrides


def check_network(data: dict[str, Any], model: Any) -> None:
    """ValueError unless the plain-JSON ``policy_kwargs`` of the zip's ``data`` (SB3 writes each
    value as JSON or, for a class, as its ``str``, beside the pickle, which is not read) give
    the :data:`NETWORK_KEYS` of the network ``model`` was built with."""
    saved = data.get("policy_kwargs")
    if not isinstance(saved, dict):
        raise ValueError("its data has no policy_kwargs object, which names the network")
    built = {key: _as_saved(value) for key, value in model.policy_kwargs.items()}
    for key in NETWORK_KEYS:
        if saved.get(key) != built.get(key):
            raise ValueError(
                f"its data's policy_kwargs {key} = {_short(saved.get(key))}, while its "
                f"policy.json and tune.rl.config build {key} = {_short(built.get(key))}"
            )


def _as_saved(value: Any) -> Any:
    """``value`` as SB3's ``data_to_json`` records it beside a pickle: its JSON, else its str."""
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError):
        return str(value)


def load_weights(model: Any, state: dict[str, Any]) -> None:
    """Put ``state`` (``policy.pth``) into ``model``'s policy: every name and shape must be the
    network's (a strict ``load_state_dict``), else ValueError."""
    try:
        model.policy.load_state_dict(state)
    except RuntimeError as exc:
        raise ValueError(
            f"its policy.pth is not the weights of the network its policy.json describes: "
            f"{_one_line(exc)}"
        ) from None
    model.policy.set_training_mode(False)


# --- loading -------------------------------------------------------------------------------------


def policy_from_files(model_path: str | os.PathLike) -> tuple[SB3Policy, dict[str, Any]]:
    """Load ``model_path`` (an SB3 zip written by ``rl train``) and its ``policy.json``: the
    predictor and the document; ValueError naming the file and what is wrong. Nothing is
    unpickled (the module docstring says how)."""
    import torch

    torch.set_num_threads(1)  # a small MLP: more threads only wait for each other (85 ms a step)
    doc = read_policy_file(model_path)
    with _located(repr(os.fspath(Path(model_path).parent / POLICY_FILE))):
        spec = policy_spec(doc)
    data, state = read_model_zip(model_path)
    with _located(f"MODEL.zip {os.fspath(model_path)!r}"):
        model = build_model(doc, spec)
        check_network(data, model)
        load_weights(model, state)
        policy = SB3Policy(model, spec.normalization, spec.action_map, spec.features)
    return policy, doc


@contextmanager
def _located(where: str) -> Iterator[None]:
    """A ValueError of the block, its message prefixed by the file ``where`` it is about."""
    try:
        yield
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_policy(model: str | os.PathLike):
    """The predictor and ``policy.json`` of ``model``; InputError naming what is wrong."""
    path = Path(model)
    if not path.is_file():
        raise InputError(f"MODEL.zip {os.fspath(model)!r} is not a file")
    try:
        return policy_from_files(path)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001  (a bug's traceback would not be one line either)
        raise InputError(
            f"MODEL.zip {os.fspath(model)!r} is not a stable-baselines3 model of its "
            f"policy.json: {_one_line(exc)}"
        ) from None
