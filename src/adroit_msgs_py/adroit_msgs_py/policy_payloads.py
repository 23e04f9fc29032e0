"""The neural-network and nearest-neighbor policy payloads, and a decoder for every policy kind.

Like `adroit_msgs_py.payloads`, each payload is a frozen dataclass validated on
construction, carried as a `bundle` in a std_msgs/Float64MultiArray on the
``policy`` topic. The arrays are plain numpy (no torch here): the controller
builds its torch network from them.

* `NeuralNetworkPolicy` (``NeuralNetworkPolicy/1``): a ReLU MLP
  u = W_L relu(... relu(W_1 z + b_1) ...) + b_L on normalized features
  z = (f - input_mean) / input_std, where f is chosen by `selector` (see
  `SELECTORS`). Time-invariant unless its selector ends in ``+time`` (then the
  episode's control step is its last input); optional constant exploration factor `chol`.
* `NearestNeighborPolicySet` (``NearestNeighborPolicySet/1``; the earlier spelling
  ``NearestNeighbourPolicySet/1`` is still decoded): N local
  `LinearGaussianPolicy` objects of one shape, each with the key value of the
  initial state it was trained from (by default the object's orientation); the
  controller runs the one whose key is nearest (Euclidean) to the episode's
  initial state.

`decode_policy(msg)` dispatches on the message's schema label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Float64MultiArray

from adroit_msgs_py import bundle
from adroit_msgs_py.payloads import LinearGaussianPolicy, _array, _expect_shape, _meta_int

SELECTOR_FULL_STATE = "full_state"
SELECTOR_PROPRIO_TOUCH = "proprio_touch"
SELECTOR_PROPRIO = "proprio"
TIME_SUFFIX = "+time"
SELECTORS: dict[str, str] = {
    SELECTOR_FULL_STATE: "the whole state vector x of the layout",
    SELECTOR_PROPRIO_TOUCH: "q, qdot, pressure (from x) then the 21 touch forces (N)",
    SELECTOR_PROPRIO: "q, qdot, pressure (from x): no object pose, no touch",
}
SELECTORS.update({f"{name}{TIME_SUFFIX}": f"{text}, then the control step t of the episode (0, 1, ... at 20 Hz)"
                  for name, text in list(SELECTORS.items())})
"""Observation selectors of the NN policy: which features feed the network, in order. A selector
ending in `TIME_SUFFIX` adds the episode's control step as the last feature: the network is then
a function of time as well, as the time-varying local controllers it imitates are."""


def timed(selector: str) -> bool:
    """Whether `selector` feeds the network the control step (ends in `TIME_SUFFIX`)."""
    return selector.endswith(TIME_SUFFIX)


def untimed(selector: str) -> str:
    """`selector` without the control step."""
    return selector.removesuffix(TIME_SUFFIX)


def with_time(selector: str) -> str:
    """The selector of `selector`'s features followed by the control step."""
    return untimed(selector) + TIME_SUFFIX

MAX_LAYERS = 64
DEFAULT_KEY_SEGMENTS: tuple[str, ...] = ("obj_rot",)
"""Default nearest-neighbor key: the object's initial orientation (rotation vector, rad)."""


def _version(value: int) -> int:
    version = int(value)
    if version < 0:
        raise ValueError(f"version: expected >= 0, got {value}")
    return version


@dataclass(frozen=True, eq=False)
class NeuralNetworkPolicy:
    """A ReLU MLP policy with its input normalization; time-invariant unless its selector is `timed`.

    Attributes:
        weights: per layer (out_i, in_i) matrices, torch's nn.Linear layout.
        biases: per layer (out_i,) vectors.
        input_mean: (n_in,) feature mean subtracted before the first layer.
        input_std: (n_in,) positive feature scale divided after subtracting the mean.
        selector: one of `SELECTORS`.
        chol: (du, du) lower-triangular exploration factor (default zeros: no noise).
        version: increasing policy version, set by the learner.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    input_mean: np.ndarray
    input_std: np.ndarray
    selector: str = SELECTOR_FULL_STATE
    chol: np.ndarray | None = None
    version: int = 0

    SCHEMA = "NeuralNetworkPolicy/1"

    def __post_init__(self) -> None:
        weights, biases = self._layers()
        n_in, du = weights[0].shape[1], weights[-1].shape[0]
        mean = _array(self.input_mean, "input_mean", 1)
        std = _array(self.input_std, "input_std", 1)
        _expect_shape(mean, "input_mean", (n_in,))
        _expect_shape(std, "input_std", (n_in,))
        if np.any(std <= 0.0):
            raise ValueError("input_std: expected positive scales")
        if self.selector not in SELECTORS:
            raise ValueError(f"selector: expected one of {sorted(SELECTORS)}, got {self.selector!r}")
        chol = _array(np.zeros((du, du)) if self.chol is None else self.chol, "chol", 2)
        _expect_shape(chol, "chol", (du, du))
        if np.any(np.triu(chol, 1) != 0.0) or np.any(np.diag(chol) < 0.0):
            raise ValueError("chol: expected a lower-triangular factor with a non-negative diagonal")
        for name, value in (("weights", weights), ("biases", biases), ("input_mean", mean),
                            ("input_std", std), ("chol", chol), ("version", _version(self.version))):
            object.__setattr__(self, name, value)

    def _layers(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        if not 1 <= len(self.weights) <= MAX_LAYERS or len(self.weights) != len(self.biases):
            raise ValueError(
                f"weights/biases: expected 1..{MAX_LAYERS} layers of each, "
                f"got {len(self.weights)} weights and {len(self.biases)} biases"
            )
        weights = tuple(_array(w, f"W{i}", 2) for i, w in enumerate(self.weights))
        biases = tuple(_array(b, f"b{i}", 1) for i, b in enumerate(self.biases))
        for i, (w, b) in enumerate(zip(weights, biases)):
            if 0 in w.shape:
                raise ValueError(f"W{i}: expected a non-empty matrix, got {w.shape}")
            _expect_shape(b, f"b{i}", (w.shape[0],))
            if i and w.shape[1] != weights[i - 1].shape[0]:
                raise ValueError(
                    f"W{i}: expected {weights[i - 1].shape[0]} inputs (outputs of W{i - 1}), got {w.shape[1]}"
                )
        return weights, biases

    @property
    def input_dim(self) -> int:
        return self.weights[0].shape[1]

    @property
    def du(self) -> int:
        return self.weights[-1].shape[0]

    @property
    def hidden_sizes(self) -> tuple[int, ...]:
        return tuple(w.shape[0] for w in self.weights[:-1])

    def to_msg(self) -> Float64MultiArray:
        arrays = {"input_mean": self.input_mean, "input_std": self.input_std, "chol": self.chol}
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            arrays[f"W{i}"], arrays[f"b{i}"] = w, b
        meta = {"selector": self.selector, "layers": str(len(self.weights)),
                "activation": "relu", "version": str(self.version)}
        return bundle.encode(self.SCHEMA, arrays, meta)

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> NeuralNetworkPolicy:
        arrays, meta = bundle.decode(msg, cls.SCHEMA)
        n_layers = _meta_int(meta, cls.SCHEMA, "layers")
        if not 1 <= n_layers <= MAX_LAYERS:
            raise ValueError(f"{cls.SCHEMA}.meta.layers: expected 1..{MAX_LAYERS}, got {n_layers}")
        if meta.get("activation") != "relu":
            raise ValueError(f"{cls.SCHEMA}.meta.activation: expected 'relu', got {meta.get('activation')!r}")
        layer_names = tuple(f"{p}{i}" for i in range(n_layers) for p in ("W", "b"))
        bundle.require(arrays, cls.SCHEMA, ("input_mean", "input_std", "chol", *layer_names))
        return cls(weights=tuple(arrays[f"W{i}"] for i in range(n_layers)),
                   biases=tuple(arrays[f"b{i}"] for i in range(n_layers)),
                   input_mean=arrays["input_mean"], input_std=arrays["input_std"],
                   selector=meta.get("selector", ""), chol=arrays["chol"],
                   version=_meta_int(meta, cls.SCHEMA, "version"))


@dataclass(frozen=True, eq=False)
class NearestNeighborPolicySet:
    """Local linear-Gaussian policies, each keyed by the initial state it was trained from.

    Attributes:
        policies: N local policies sharing (T, du, dx) and dt.
        keys: (N, key_dim) key value of each policy's initial state, e.g. the
            object's initial rotation vector (rad).
        key_segments: state-layout segments whose concatenation is the key
            (default ``("obj_rot",)``); key_dim must equal their total size.
        version: increasing policy version, set by the learner.
    """

    policies: tuple[LinearGaussianPolicy, ...]
    keys: np.ndarray
    key_segments: tuple[str, ...] = DEFAULT_KEY_SEGMENTS
    version: int = 0

    SCHEMA = "NearestNeighborPolicySet/1"
    LEGACY_SCHEMAS = ("NearestNeighbourPolicySet/1",)
    """Earlier spellings of `SCHEMA`, still decoded so that existing files and senders keep working."""
    _STACKED = ("K", "k", "chol", "x_nominal", "u_nominal")

    def __post_init__(self) -> None:
        policies = tuple(self.policies)
        if not policies or not all(isinstance(p, LinearGaussianPolicy) for p in policies):
            raise ValueError("policies: expected at least one LinearGaussianPolicy")
        first = policies[0]
        for i, p in enumerate(policies[1:], start=1):
            if p.K.shape != first.K.shape or p.dt != first.dt:
                raise ValueError(
                    f"policies[{i}]: expected K {first.K.shape} and dt {first.dt} like policies[0], "
                    f"got {p.K.shape} and {p.dt}"
                )
        keys = _array(self.keys, "keys", 2)
        if keys.shape[0] != len(policies) or keys.shape[1] == 0:
            raise ValueError(f"keys: expected ({len(policies)}, key_dim > 0), got {keys.shape}")
        segments = tuple(str(s) for s in self.key_segments)
        if not segments or any(not s or "," in s for s in segments):
            raise ValueError(f"key_segments: expected non-empty segment names, got {self.key_segments!r}")
        for name, value in (("policies", policies), ("keys", keys), ("key_segments", segments),
                            ("version", _version(self.version))):
            object.__setattr__(self, name, value)

    @property
    def horizon(self) -> int:
        return self.policies[0].horizon

    @property
    def dx(self) -> int:
        return self.policies[0].dx

    @property
    def du(self) -> int:
        return self.policies[0].du

    def nearest(self, key: np.ndarray) -> int:
        """Index of the policy whose key is nearest (Euclidean) to `key` (key_dim,); ties -> lowest index."""
        key = np.asarray(key, dtype=np.float64).reshape(-1)
        if key.shape != (self.keys.shape[1],):
            raise ValueError(f"key: expected {self.keys.shape[1]} values, got {key.size}")
        return int(np.argmin(np.linalg.norm(self.keys - key, axis=1)))

    def to_msg(self) -> Float64MultiArray:
        arrays = {name: np.stack([getattr(p, name) for p in self.policies]) for name in self._STACKED}
        arrays["keys"] = self.keys
        arrays["local_versions"] = np.array([p.version for p in self.policies], dtype=np.float64)
        meta = {"key_segments": ",".join(self.key_segments), "dt": repr(self.policies[0].dt),
                "version": str(self.version)}
        return bundle.encode(self.SCHEMA, arrays, meta)

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> NearestNeighborPolicySet:
        label = msg.layout.dim[0].label.removeprefix("schema=") if msg.layout.dim else ""
        arrays, meta = bundle.decode(msg, label if label in cls.LEGACY_SCHEMAS else cls.SCHEMA)
        bundle.require(arrays, cls.SCHEMA, ("keys", "local_versions", *cls._STACKED))
        try:
            dt = float(meta["dt"])
        except (KeyError, ValueError):
            raise ValueError(f"{cls.SCHEMA}.meta.dt: expected a period in s, got {meta.get('dt')!r}") from None
        n = arrays["keys"].shape[0] if arrays["keys"].ndim == 2 else -1
        for name in (*cls._STACKED, "local_versions"):
            if arrays[name].ndim < 1 or arrays[name].shape[0] != n:
                raise ValueError(f"{cls.SCHEMA}.{name}: expected {n} stacked policies, got shape {arrays[name].shape}")
        policies = tuple(
            LinearGaussianPolicy(dt=dt, version=int(arrays["local_versions"][i]),
                                 **{name: arrays[name][i] for name in cls._STACKED})
            for i in range(n)
        )
        return cls(policies=policies, keys=arrays["keys"],
                   key_segments=tuple(meta.get("key_segments", "").split(",")),
                   version=_meta_int(meta, cls.SCHEMA, "version"))


Policy = LinearGaussianPolicy | NeuralNetworkPolicy | NearestNeighborPolicySet
POLICY_TYPES: dict[str, type] = {
    cls.SCHEMA: cls for cls in (LinearGaussianPolicy, NeuralNetworkPolicy, NearestNeighborPolicySet)
}
"""Every policy payload type by its schema label."""
_LEGACY_POLICY_TYPES: dict[str, type] = {schema: NearestNeighborPolicySet
                                         for schema in NearestNeighborPolicySet.LEGACY_SCHEMAS}


def schema_of(msg: Float64MultiArray) -> str:
    """The schema label (``name/version``) of a bundle message; ValueError if it has none."""
    dims = msg.layout.dim
    label = dims[0].label if dims else ""
    if not label.startswith("schema="):
        raise ValueError(f"schema: expected a first layout label 'schema=<name>/<version>', got {label!r}")
    return label[len("schema="):]


def decode_policy(msg: Float64MultiArray) -> Policy:
    """Decode any policy payload by its schema; ValueError names an unknown schema or the defect."""
    schema = schema_of(msg)
    try:
        cls = POLICY_TYPES[schema] if schema in POLICY_TYPES else _LEGACY_POLICY_TYPES[schema]
    except KeyError:
        raise ValueError(f"schema: unknown policy schema {schema!r}; expected one of {sorted(POLICY_TYPES)}") from None
    return cls.from_msg(msg)

