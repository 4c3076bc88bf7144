"""The project's policy files: weights that cannot execute code, and what the policy was trained on.

A policy folder holds ``policy.safetensors`` (the actor's weights, float32, in Hugging Face's
safetensors format: raw arrays, no code) and ``policy.json`` (plain JSON: the architecture, the
tier, the observed channels and the frame stack, any observation normalisation, and how it was
trained). Loading them unpickles nothing. A Stable-Baselines3 ``model.zip`` is different: its
``data`` entries and a ``vecnormalize.pkl`` are pickles, which run whatever code a crafted file
holds while they load, so :func:`convert_sb3` refuses them unless told ``trust=True`` (for files
you made yourself).

The actor is SB3's MLP: ``mean(o) = W_n tanh(... tanh(W_1 o + b_1) ...) + b_n`` on the (optionally
normalised) observation, and for the resting policy (:class:`agents.policies.RestingPolicy`) its
value at the observation of the plate at rest is subtracted: the same observation with every
channel but the operating point's (:data:`~flutter_env.envs.plate_flutter_ground.OPERATING_POINT`)
set to zero. The action is the mean clipped to [-1, 1] (SB3's deterministic action of PPO), or
squashed by ``tanh`` for SAC (``"squash": "tanh"``: the deterministic action of its squashed
Gaussian). A recurrent policy (sb3-contrib's RecurrentPPO, ``"lstm_hidden": n``) runs an LSTM of
``n`` cells on the observation and the MLP on its output (:class:`RecurrentActor`): it keeps its
cells between steps and forgets them at :meth:`RecurrentActor.reset`.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from flutter_env.envs.observer import OBSERVATION_SCALES, OPERATING_POINT

__all__ = [
    "PolicyFile",
    "RANDOMISED",
    "RESIDUAL_BASES",
    "read_policy_file",
    "MLPActor",
    "RecurrentActor",
    "make_actor",
    "UnsafePolicyFile",
    "PolicyMismatch",
    "load_policy",
    "save_policy",
    "actor_from_sb3",
    "convert_sb3",
    "FORMAT",
    "WEIGHTS",
    "METADATA",
]

FORMAT = 1  # bump when the layout of policy.json or the weights' names change
WEIGHTS = "policy.safetensors"
METADATA = "policy.json"
# how an actor's mean becomes its action in [-1, 1]: PPO's deterministic action clips its Gaussian's
# mean, SAC's squashes it
SQUASHES = ("clip", "tanh")
# what a policy trained with domain randomisation ("dr", as the field calls it) was drawn over,
# (plate, hardware), and the suffix of its name (PolicyFile.controller_name) with what it says
_RANDOMISATIONS = {(True, True): ("_full_dr", "randomised plate and hardware"),
                   (True, False): ("_plate_dr", "randomised plate"),
                   (False, True): ("_dr", "randomised hardware")}  # fmt: skip
# each suffix and its words, the longest first: a name's end is matched against them in order,
# and every suffix ends in "_dr"
RANDOMISED = dict(_RANDOMISATIONS.values())
# the loops a residual policy may correct: the tier's gain-scheduled LQG, or its phased loop
RESIDUAL_BASES = ("gain_scheduled_lqg", "phased_lqg")


class UnsafePolicyFile(ValueError):
    """A policy file that would run code while it loads (a pickle), refused."""


class PolicyMismatch(ValueError):
    """A policy loaded for a tier, observations or frame stack it was not trained on."""


@dataclass(frozen=True)
class PolicyFile:
    """What ``policy.json`` says of a policy.

    ``observations``: the env's observed channels, in order; ``history_length``: frames stacked
    (newest last); ``resting``: the mean at the rest observation is subtracted; ``normalisation``:
    ``{"mean", "var", "epsilon", "clip"}`` of SB3's ``VecNormalize`` (``None``: the env's scaled
    observations are used as they are); ``residual``: ``{"base": BASE, "bound": b}`` for a
    correction to the tier's gain-scheduled LQG (``"gain_scheduled_lqg"``) or to its phased loop
    (``"phased_lqg"``, :class:`agents.controllers.PhasedLQG`; :mod:`agents.residual`), with
    ``"corrects": false`` for a policy that reads that loop's command and acts alone; ``None`` for
    a policy that acts alone on the observation; ``squash``: how the mean becomes an action in [-1, 1], ``"clip"``
    (PPO) or ``"tanh"`` (SAC); ``lstm_hidden``: the cells of a recurrent policy's LSTM (``None``:
    a feed-forward policy); ``training``: how it was trained (free-form JSON).
    """

    tier: str
    algorithm: str
    observations: tuple[str, ...]
    history_length: int
    resting: bool
    layers: int
    activation: str = "tanh"
    normalisation: dict | None = None
    residual: dict | None = None
    squash: str = "clip"
    lstm_hidden: int | None = None
    training: dict = field(default_factory=dict)
    format: int = FORMAT

    def __post_init__(self) -> None:
        unknown = [name for name in self.observations if name not in OBSERVATION_SCALES]
        if unknown or not self.observations:
            raise ValueError(f"{METADATA}: unknown observations {unknown}; the env observes {list(OBSERVATION_SCALES)}")
        if not (isinstance(self.history_length, int) and self.history_length >= 1):
            raise ValueError(f"{METADATA}: history_length must be a positive integer, got {self.history_length!r}")
        if self.activation != "tanh":
            raise ValueError(f"{METADATA}: only tanh MLPs are supported, got activation {self.activation!r}")
        if self.squash not in SQUASHES:
            raise ValueError(f"{METADATA}: squash must be one of {list(SQUASHES)}, got {self.squash!r}")
        if self.lstm_hidden is not None:
            if not (isinstance(self.lstm_hidden, int) and self.lstm_hidden >= 1):
                raise ValueError(f"{METADATA}: lstm_hidden must be a positive integer, got {self.lstm_hidden!r}")
            if self.resting or self.residual is not None:
                raise ValueError(f"{METADATA}: a recurrent policy cannot be resting or residual (not built)")
        if self.residual is not None and (
            self.residual.get("base") not in RESIDUAL_BASES
            or not 0 < self.residual.get("bound", 0) <= 2
            or not isinstance(self.residual.get("corrects", True), bool)
            or set(self.residual) - {"base", "bound", "corrects"}
        ):
            raise ValueError(f"{METADATA}: residual must be {{'base': one of {list(RESIDUAL_BASES)}, 'bound': "
                             f"(0, 2], optionally 'corrects': true or false}}, got {self.residual!r}")  # fmt: skip
        object.__setattr__(self, "observations", tuple(self.observations))

    @property
    def observation_size(self) -> int:
        return len(self.observations) * self.history_length

    @property
    def corrects(self) -> bool:
        """Whether the action is a correction added to a classical loop's command (a residual
        policy); ``False`` for a policy that acts alone, reading that command or not."""
        return self.residual is not None and self.residual.get("corrects", True)

    @property
    def controller_name(self) -> str:
        """The benchmark's name of the policy: its algorithm, and after it ``_dr`` where it was
        trained on randomised hardware (``train.py --randomise-hardware``), ``_plate_dr`` on
        randomised plates (``--randomise-plate``), ``_full_dr`` on both, so that each kind of run
        is aggregated apart (:data:`RANDOMISED`)."""
        plate, hardware = (bool(self.training.get(f"randomise_{part}")) for part in ("plate", "hardware"))
        suffix, _ = _RANDOMISATIONS.get((plate, hardware), ("", ""))
        return self.algorithm + suffix

    @property
    def input_size(self) -> int:
        """What the actor reads: the observation, and for a residual policy its base's command
        (clipped to [-1, 1]) after it."""
        return self.observation_size + (1 if self.residual is not None else 0)

    @property
    def head_input_size(self) -> int:
        """What the MLP reads: the LSTM's output for a recurrent policy, else :attr:`input_size`."""
        return self.input_size if self.lstm_hidden is None else self.lstm_hidden

    def env_arguments(self) -> dict:
        """The env arguments that give the policy the observation it was trained on."""
        return {"observations": self.observations, "history_length": self.history_length}

    def rest_mask(self) -> np.ndarray:
        """``(input_size,)``: 1 on the operating-point channels (kept at rest), 0 elsewhere (the
        base's command, too, is 0 at rest)."""
        frame = np.array([name in OPERATING_POINT for name in self.observations], dtype=np.float32)
        extra = np.zeros(self.input_size - self.observation_size, dtype=np.float32)
        return np.concatenate([np.tile(frame, self.history_length), extra])


class MLPActor:
    """The deterministic action of an SB3 MLP actor, in NumPy.

    Parameters
    ----------
    spec
        The policy's description.
    weights
        ``pi.K.weight`` ``(out, in)`` and ``pi.K.bias`` ``(out,)`` for each hidden layer ``K``,
        and ``action.weight`` ``(1, hidden)``, ``action.bias`` ``(1,)``; float32.
    """

    def __init__(self, spec: PolicyFile, weights: dict[str, np.ndarray]) -> None:
        names = [f"pi.{k}" for k in range(spec.layers)] + ["action"]
        missing = [f"{n}.{p}" for n in names for p in ("weight", "bias") if f"{n}.{p}" not in weights]
        if missing:
            raise ValueError(f"{WEIGHTS}: missing tensors {missing}")
        self.spec = spec
        self.layers = [(np.asarray(weights[f"{n}.weight"], np.float32), np.asarray(weights[f"{n}.bias"], np.float32))
                       for n in names]  # fmt: skip
        inputs = self.layers[0][0].shape[1]
        if inputs != spec.head_input_size:
            extra = " + the base's command" if spec.residual is not None else ""
            described = f"{len(spec.observations)} channels x {spec.history_length} frames{extra} = {spec.input_size}"
            if spec.lstm_hidden is not None:  # the MLP reads the LSTM's cells, not the observation
                described = f"an LSTM of {spec.lstm_hidden} cells"
            raise ValueError(f"{WEIGHTS}: the first layer takes {inputs} inputs, but {METADATA} describes {described}")
        self._mask = spec.rest_mask()
        norm = spec.normalisation
        if norm is not None:
            self._mean = np.asarray(norm["mean"], np.float32)
            self._scale = np.sqrt(np.asarray(norm["var"], np.float32) + np.float32(norm["epsilon"]))
            self._clip = float(norm["clip"])

    def _normalise(self, obs: np.ndarray) -> np.ndarray:
        if self.spec.normalisation is None:
            return obs
        return np.clip((obs - self._mean) / self._scale, -self._clip, self._clip).astype(np.float32)

    def reset(self) -> None:
        """Start an episode: nothing to forget (a recurrent actor forgets its cells)."""

    def mean(self, inputs: np.ndarray) -> np.ndarray:
        """``(n, 1)`` means of the MLP on ``(n, head_input_size)`` inputs (the observation, or a
        recurrent actor's LSTM output)."""
        x = inputs
        for weight, bias in self.layers[:-1]:
            x = np.tanh(x @ weight.T + bias)
        weight, bias = self.layers[-1]
        return x @ weight.T + bias

    def _features(self, obs: np.ndarray) -> np.ndarray:
        """What the MLP reads of a (normalised) observation: the observation itself here."""
        return obs

    def _mean_action(self, obs: np.ndarray) -> np.ndarray:
        return self.mean(self._features(self._normalise(obs)))

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """``(n, inputs)`` or ``(inputs,)`` inputs (:attr:`PolicyFile.input_size`) -> ``(n, 1)``
        or ``(1,)`` actions in [-1, 1]."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        mean = self._mean_action(obs)
        if self.spec.resting:
            mean = mean - self._mean_action(obs * self._mask)
        action = (np.tanh(mean) if self.spec.squash == "tanh" else np.clip(mean, -1.0, 1.0)).astype(np.float32)
        return action[0] if single else action


class RecurrentActor(MLPActor):
    """The deterministic action of sb3-contrib's LSTM actor (RecurrentPPO's ``lstm_actor``, one
    layer), in NumPy: ``h, c`` updated by PyTorch's LSTM cell on each (normalised) observation,
    then the MLP of :class:`MLPActor` on ``h``.

    Parameters
    ----------
    spec
        The policy's description, with ``lstm_hidden`` cells.
    weights
        Those of :class:`MLPActor` (its first layer reading ``lstm_hidden`` inputs), and
        ``lstm.weight_ih`` ``(4 lstm_hidden, inputs)``, ``lstm.weight_hh``
        ``(4 lstm_hidden, lstm_hidden)``, ``lstm.bias_ih``, ``lstm.bias_hh`` ``(4 lstm_hidden,)``
        (PyTorch's gate order: input, forget, cell, output).

    Each call is one step of every plate in the batch (``(n, inputs)``: n plates, each with its
    own cells); :meth:`reset` starts every plate afresh, as an episode start does in sb3-contrib.
    """

    def __init__(self, spec: PolicyFile, weights: dict[str, np.ndarray]) -> None:
        if spec.lstm_hidden is None:
            raise ValueError(f"{METADATA}: a recurrent actor needs lstm_hidden")
        missing = [n for n in LSTM_TENSORS if n not in weights]
        if missing:
            raise ValueError(f"{WEIGHTS}: missing tensors {missing}")
        super().__init__(spec, weights)
        self._hidden: int = spec.lstm_hidden
        self._lstm = [np.asarray(weights[n], np.float32) for n in LSTM_TENSORS]
        cells = 4 * spec.lstm_hidden
        shapes = [(cells, spec.input_size), (cells, spec.lstm_hidden), (cells,), (cells,)]
        wrong = [f"{n} {w.shape} (expected {e})" for n, w, e in zip(LSTM_TENSORS, self._lstm, shapes) if w.shape != e]
        if wrong:
            raise ValueError(f"{WEIGHTS}: {', '.join(wrong)} for {METADATA}'s {spec.input_size} inputs")
        self.reset()

    def reset(self) -> None:
        self._cells: tuple[np.ndarray, np.ndarray] | None = None

    def _features(self, obs: np.ndarray) -> np.ndarray:
        """One LSTM step of every plate: its new ``h``, ``(n, lstm_hidden)``."""
        w_ih, w_hh, b_ih, b_hh = self._lstm
        if self._cells is None or self._cells[0].shape[0] != obs.shape[0]:
            zeros = np.zeros((obs.shape[0], self._hidden), np.float32)
            self._cells = (zeros, zeros.copy())
        h, c = self._cells
        i, f, g, o = np.split(obs @ w_ih.T + b_ih + h @ w_hh.T + b_hh, 4, axis=1)
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
        h = _sigmoid(o) * np.tanh(c)
        self._cells = (h, c)
        return h


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # the logistic function, without exp's overflow


LSTM_TENSORS = ("lstm.weight_ih", "lstm.weight_hh", "lstm.bias_ih", "lstm.bias_hh")


def make_actor(spec: PolicyFile, weights: dict[str, np.ndarray]) -> MLPActor:
    """The actor that ``spec`` describes (recurrent or not), with ``weights``."""
    return (MLPActor if spec.lstm_hidden is None else RecurrentActor)(spec, weights)


def save_policy(directory: str | Path, spec: PolicyFile, weights: dict[str, np.ndarray]) -> Path:
    """Write ``policy.safetensors`` and ``policy.json`` to ``directory``; returns it."""
    from safetensors.numpy import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    make_actor(spec, weights)  # refuse weights that do not fit the description before writing
    save_file({k: np.ascontiguousarray(v, dtype=np.float32) for k, v in weights.items()}, str(directory / WEIGHTS))
    (directory / METADATA).write_text(json.dumps(asdict(spec), indent=2) + "\n")
    return directory


def _missing(directory: Path) -> Exception:
    """The error for a folder without a complete policy: SB3's pickles are refused, not read."""
    if (directory / "model.zip").exists():
        return UnsafePolicyFile(
            f"{directory} holds a Stable-Baselines3 model.zip but no {WEIGHTS} and {METADATA}: SB3's zip and "
            "vecnormalize.pkl are pickles, which can run code while they load. If you made that file yourself, "
            f"convert it once with agents.policy_file.convert_sb3({str(directory)!r}, tier=..., trust=True)"
        )
    return FileNotFoundError(f"no policy in {directory} (no {WEIGHTS} and {METADATA}); train one with train.py")


def read_policy_file(directory: str | Path) -> PolicyFile:
    """What ``directory``'s ``policy.json`` says of its policy, validated (its weights unread)."""
    directory = Path(directory)
    metadata = directory / METADATA
    if not metadata.exists():
        raise _missing(directory)
    try:
        data = json.loads(metadata.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{metadata} is not valid JSON ({err})") from None
    found = data.get("format") if isinstance(data, dict) else None
    if found != FORMAT:
        raise ValueError(f"{metadata}: format {found!r}, expected {FORMAT} (not a policy file of this version)")
    try:
        return PolicyFile(**data)
    except TypeError as err:
        raise ValueError(f"{metadata}: {err}") from None


def load_policy(directory: str | Path) -> MLPActor:
    """The actor saved in ``directory`` (no pickle is read). A folder holding only SB3's
    ``model.zip`` is refused with :class:`UnsafePolicyFile`, which says how to convert it."""
    from safetensors.numpy import load_file

    directory = Path(directory)
    weights = directory / WEIGHTS
    if not weights.exists():
        raise _missing(directory)
    spec = read_policy_file(directory)
    try:
        tensors = load_file(str(weights))
    except Exception as err:  # safetensors raises its own error types for damaged files
        raise ValueError(f"{weights} is not a valid safetensors file ({err})") from None
    return make_actor(spec, tensors)


def actor_from_sb3(policy, spec: PolicyFile) -> dict[str, np.ndarray]:
    """The actor's weights of an SB3 ``ActorCriticPolicy`` with an MLP extractor (PPO; with
    sb3-contrib's ``lstm_actor`` before it for RecurrentPPO) or of a ``SACPolicy`` (its actor's
    ``latent_pi`` and ``mu``), named as :class:`MLPActor` and :class:`RecurrentActor` read them
    (a copy: the model may go on training)."""
    state = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in policy.state_dict().items()}
    hidden, action = ("actor.latent_pi.", "actor.mu") if "actor.mu.weight" in state else \
        ("mlp_extractor.policy_net.", "action_net")  # fmt: skip
    linear = sorted({int(k[len(hidden) :].split(".")[0]) for k in state if k.startswith(hidden)})
    if len(linear) != spec.layers:
        raise ValueError(f"the SB3 policy has {len(linear)} hidden layers, the description says {spec.layers}")
    weights = {}
    for k, index in enumerate(linear):
        for part in ("weight", "bias"):
            weights[f"pi.{k}.{part}"] = state[f"{hidden}{index}.{part}"].copy()
    for part in ("weight", "bias"):
        weights[f"action.{part}"] = state[f"{action}.{part}"].copy()
    if (spec.lstm_hidden is not None) != ("lstm_actor.weight_ih_l0" in state):
        raise ValueError(f"the SB3 policy {'has no' if spec.lstm_hidden else 'has an'} LSTM actor, the description "
                         f"says lstm_hidden={spec.lstm_hidden}")  # fmt: skip
    for name in LSTM_TENSORS if spec.lstm_hidden is not None else ():
        weights[name] = state[f"lstm_actor.{name.split('.')[1]}_l0"].copy()
    return weights


def convert_sb3(directory: str | Path, tier: str, trust: bool = False, out: str | Path | None = None) -> Path:
    """Convert a Stable-Baselines3 policy folder (``model.zip``, ``vecnormalize.pkl``,
    ``config.json``) into the project's safe files, in ``out`` (default: the same folder).

    Loading SB3's files unpickles them, which runs any code they carry: this refuses with
    :class:`UnsafePolicyFile` unless ``trust=True``. ``config.json`` (the training configuration,
    plain JSON) gives the observations and the frame stack; without it the policy cannot be
    described and the conversion is refused.
    """
    directory = Path(directory)
    model_file = directory / "model.zip"
    if not model_file.exists():
        raise FileNotFoundError(f"no Stable-Baselines3 model.zip in {directory}")
    if not trust:
        with zipfile.ZipFile(model_file) as archive:
            data = archive.read("data").decode() if "data" in archive.namelist() else ""
        serialized = ":serialized:" in data
        raise UnsafePolicyFile(
            f"{model_file} is a Stable-Baselines3 archive"
            + (" with pickled entries" if serialized else "")
            + ", and loading it (or vecnormalize.pkl) can run code it carries: pass trust=True only for a file you made"
        )
    config_file = directory / "config.json"
    if not config_file.exists():
        raise PolicyMismatch(f"{directory} has no config.json: its observations and frame stack are unknown")
    import pickle

    from stable_baselines3 import PPO

    config = json.loads(config_file.read_text())
    if config.get("task", tier) != tier:
        raise PolicyMismatch(f"{directory} was trained on the {config['task']} tier, not {tier}")
    from flutter_env.envs.tiers import TIERS

    observations = tuple(config.get("observations") or TIERS[tier].settings.get("observations", OUTPUTS_DEFAULT))
    model = PPO.load(model_file, device="cpu")
    normalisation = None
    stats = directory / "vecnormalize.pkl"
    if stats.exists():
        with stats.open("rb") as handle:
            normalize = pickle.load(handle)  # trusted above
        if normalize.norm_obs:
            rms = normalize.obs_rms
            normalisation = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "epsilon": float(normalize.epsilon),
                             "clip": float(normalize.clip_obs)}  # fmt: skip
    spec = PolicyFile(
        tier=tier,
        algorithm="ppo",
        observations=observations,
        history_length=int(config.get("history_length", 1)),
        resting=config.get("policy", "mlp") == "resting",
        layers=len(config.get("net_arch", (64, 64))),
        normalisation=normalisation,
        training=config,
    )
    return save_policy(out or directory, spec, actor_from_sb3(model.policy, spec))


OUTPUTS_DEFAULT = ("h", "h_rate", "theta", "theta_rate")  # PlateFlutterGround-v0's observed channels
