"""Policy files: every policy kind saved and loaded in safe formats.

A file holds exactly what the ``policy`` message holds: the payload's schema
(``LinearGaussianPolicy/1``, ``NeuralNetworkPolicy/1``, ``NearestNeighborPolicySet/1``;
files written with the earlier spelling ``NearestNeighbourPolicySet/1`` still load),
its string metadata and its named float64 arrays, plus a file-format tag.
Loading rebuilds the message and decodes it, so a file is validated by the
same code as a message.

* ``.npz``: `numpy.savez` of the arrays plus ``__format__``, ``__schema__`` and
  ``__meta__`` (``key=value`` strings); read with ``allow_pickle=False``.
* ``.pt``: `torch.save` of ``{"format", "schema", "meta", "arrays"}`` (tensors and
  strings only); read with ``weights_only=True``. Convenient for NN policies.

Any kind may use either suffix. A wrong, truncated or mismatched file raises
`PolicyFileError` naming the file and the problem.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from adroit_msgs_py import bundle
from adroit_msgs_py.policy_payloads import Policy, decode_policy, schema_of

FILE_FORMAT = "adroit_policy_file/1"
SUFFIXES = (".npz", ".pt")
_RESERVED = ("__format__", "__schema__", "__meta__")


class PolicyFileError(ValueError):
    """A policy file that cannot be read as a policy; the message names the file and the problem."""


def _contents(policy: Policy) -> tuple[str, dict[str, np.ndarray], dict[str, str]]:
    msg = policy.to_msg()
    schema = schema_of(msg)
    arrays, meta = bundle.decode(msg, schema)
    return schema, arrays, meta


def _suffix(path: Path) -> str:
    if path.suffix not in SUFFIXES:
        raise PolicyFileError(f"{path}: unsupported suffix {path.suffix!r}; expected one of {list(SUFFIXES)}")
    return path.suffix


def save_policy(path: str | Path, policy: Policy) -> Path:
    """Write `policy` to `path` (.npz or .pt); returns the path."""
    path = Path(path)
    suffix = _suffix(path)
    schema, arrays, meta = _contents(policy)
    clash = [name for name in arrays if name in _RESERVED]
    if clash:
        raise PolicyFileError(f"{path}: array names {clash} are reserved")
    if suffix == ".npz":
        with open(path, "wb") as f:  # a file object keeps numpy from appending a second .npz
            np.savez(f, __format__=np.array(FILE_FORMAT), __schema__=np.array(schema),
                     __meta__=np.array([f"{k}={v}" for k, v in meta.items()], dtype=str), **arrays)
    else:
        import torch
        torch.save({"format": FILE_FORMAT, "schema": schema, "meta": dict(meta),
                    "arrays": {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}}, path)
    return path


def load_policy(path: str | Path) -> Policy:
    """Read a policy file; raises PolicyFileError naming what is wrong."""
    path = Path(path)
    suffix = _suffix(path)
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such file")
    schema, arrays, meta = _read_npz(path) if suffix == ".npz" else _read_pt(path)
    try:
        return decode_policy(bundle.encode(schema, arrays, meta))
    except ValueError as err:
        raise PolicyFileError(f"{path}: {err}") from None


def _read_npz(path: Path) -> tuple[str, dict[str, np.ndarray], dict[str, str]]:
    # np.load treats anything that is not a zip or .npy as a pickle: check first.
    if not zipfile.is_zipfile(path):
        raise PolicyFileError(f"{path}: not a readable npz archive (truncated or wrong file?): no zip directory")
    try:
        with np.load(path, allow_pickle=False) as data:
            content = {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, EOFError, OSError) as err:
        raise PolicyFileError(f"{path}: not a readable npz archive (truncated or wrong file?): {err}") from None
    except ValueError as err:  # object arrays need pickle, which is refused
        raise PolicyFileError(f"{path}: unsafe or corrupt npz content: {err}") from None
    missing = [name for name in _RESERVED if name not in content]
    if missing:
        raise PolicyFileError(f"{path}: not a policy file, missing entries {missing}")
    _check_format(path, str(content.pop("__format__")))
    schema = str(content.pop("__schema__"))
    meta = _parse_meta(path, [str(m) for m in content.pop("__meta__").reshape(-1)])
    return schema, _float_arrays(path, content), meta


def _read_pt(path: Path) -> tuple[str, dict[str, np.ndarray], dict[str, str]]:
    import pickle

    import torch
    try:
        content = torch.load(path, weights_only=True, map_location="cpu")
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile) as err:
        raise PolicyFileError(f"{path}: not a readable torch file (truncated, wrong or unsafe?): {err}") from None
    if not isinstance(content, dict) or set(content) != {"format", "schema", "meta", "arrays"}:
        keys = sorted(content) if isinstance(content, dict) else type(content).__name__
        raise PolicyFileError(f"{path}: not a policy file, expected keys format/schema/meta/arrays, got {keys}")
    _check_format(path, content["format"])
    if not isinstance(content["meta"], dict) or not isinstance(content["arrays"], dict):
        raise PolicyFileError(f"{path}: meta and arrays must be dictionaries")
    arrays = {}
    for name, value in content["arrays"].items():
        if not isinstance(value, torch.Tensor):
            raise PolicyFileError(f"{path}: array {name!r} is a {type(value).__name__}, expected a tensor")
        arrays[name] = value.numpy()
    return str(content["schema"]), _float_arrays(path, arrays), {str(k): str(v) for k, v in content["meta"].items()}


def _check_format(path: Path, found: str) -> None:
    if found != FILE_FORMAT:
        raise PolicyFileError(f"{path}: file format {found!r}, expected {FILE_FORMAT!r}")


def _parse_meta(path: Path, entries: list[str]) -> dict[str, str]:
    meta = {}
    for entry in entries:
        key, sep, value = entry.partition("=")
        if not sep:
            raise PolicyFileError(f"{path}: malformed metadata entry {entry!r}")
        meta[key] = value
    return meta


def _float_arrays(path: Path, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    bad = [name for name, value in arrays.items() if value.dtype != np.float64]
    if bad:
        raise PolicyFileError(f"{path}: arrays {bad} are not float64")
    return arrays
