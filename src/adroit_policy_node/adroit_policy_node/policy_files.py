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

Sizes are checked before anything is allocated: a file over `MAX_FILE_BYTES` is
refused unread; an ``.npz`` is read member by member, each ``.npy`` header (shape
and dtype) checked against `MAX_ARRAY_BYTES`, the total against `MAX_FILE_BYTES`
and the dtypes against what a policy holds before its data is read; a ``.pt``'s
zip members (the tensors' storages) are checked the same way before
`torch.load`, and the loaded tensors again.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from adroit_msgs_py import bundle
from adroit_msgs_py.policy_payloads import Policy, decode_policy, schema_of

FILE_FORMAT = "adroit_policy_file/1"
SUFFIXES = (".npz", ".pt")
_RESERVED = ("__format__", "__schema__", "__meta__")

MAX_ARRAY_BYTES = 256 * 2**20
"""Largest array a policy file may declare, bytes (256 MiB; the largest policy set is a few MiB)."""
MAX_FILE_BYTES = 256 * 2**20
"""Largest policy file, and largest total of the arrays it declares, bytes (256 MiB)."""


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
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise PolicyFileError(f"{path}: {_bytes(size)}, over the {_bytes(MAX_FILE_BYTES)} cap on policy files")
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
        with zipfile.ZipFile(path) as archive:
            members = [info for info in archive.infolist() if not info.is_dir()]
            headers = {_array_name(path, info): (info, _npy_header(path, archive, info)) for info in members}
            _check_declared(path, {name: header for name, (_, header) in headers.items()})
            content = {name: _read_npy_data(path, archive, info, name, header)
                       for name, (info, header) in headers.items()}
    except (zipfile.BadZipFile, EOFError, OSError) as err:
        raise PolicyFileError(f"{path}: not a readable npz archive (truncated or wrong file?): {err}") from None
    _check_format(path, str(content.pop("__format__")))
    schema = str(content.pop("__schema__"))
    meta = _parse_meta(path, [str(m) for m in content.pop("__meta__").reshape(-1)])
    return schema, _float_arrays(path, content), meta


_Header = tuple[tuple[int, ...], bool, np.dtype, int]
"""A ``.npy`` header: shape, Fortran order, dtype, and the offset of the data in the member."""


def _array_name(path: Path, info: zipfile.ZipInfo) -> str:
    if not info.filename.endswith(".npy"):
        raise PolicyFileError(f"{path}: not a policy file, entry {info.filename!r} is not a .npy array")
    return info.filename.removesuffix(".npy")


def _npy_header(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> _Header:
    """The declared shape and dtype of one member, read from its header alone (no data)."""
    name = info.filename.removesuffix(".npy")
    with archive.open(info) as member:
        try:
            version = np.lib.format.read_magic(member)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
            else:  # 3.0 only adds UTF-8 field names of structured dtypes, which no policy has
                raise ValueError(f"npy format version {version[0]}.{version[1]} is not supported")
        except ValueError as err:
            raise PolicyFileError(f"{path}: unsafe or corrupt npz content: array {name!r}: {err}") from None
        return tuple(int(n) for n in shape), bool(fortran), dtype, member.tell()


def _check_declared(path: Path, headers: dict[str, _Header]) -> None:
    """Entries, dtypes and declared sizes, before any array's data is read."""
    missing = [name for name in _RESERVED if name not in headers]
    if missing:
        raise PolicyFileError(f"{path}: not a policy file, missing entries {missing}")
    total = 0
    for name, (shape, _, dtype, _) in headers.items():
        if dtype.hasobject:
            raise PolicyFileError(f"{path}: unsafe or corrupt npz content: array {name!r} has dtype "
                                  f"{dtype}, which needs pickle (refused)")
        if name in _RESERVED and dtype.kind != "U":
            raise PolicyFileError(f"{path}: entry {name!r} has dtype {dtype}, expected a string")
        nbytes = math.prod(shape) * dtype.itemsize
        if nbytes > MAX_ARRAY_BYTES:
            raise PolicyFileError(f"{path}: array {name!r} declares shape {shape} {dtype}, {_bytes(nbytes)}, "
                                  f"over the {_bytes(MAX_ARRAY_BYTES)} cap per array")
        total += nbytes
    if total > MAX_FILE_BYTES:
        raise PolicyFileError(f"{path}: arrays declaring {_bytes(total)} in all, over the "
                              f"{_bytes(MAX_FILE_BYTES)} cap per file")
    not_float = [name for name, (_, _, dtype, _) in headers.items()
                 if name not in _RESERVED and dtype != np.float64]
    if not_float:
        raise PolicyFileError(f"{path}: arrays {not_float} are not float64")


def _read_npy_data(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo, name: str,
                   header: _Header) -> np.ndarray:
    shape, fortran, dtype, offset = header
    nbytes = math.prod(shape) * dtype.itemsize
    if offset + nbytes > info.file_size:  # the zip directory's own size: checked before allocating
        raise PolicyFileError(f"{path}: unsafe or corrupt npz content: array {name!r} declares "
                              f"{_bytes(nbytes)}, its entry holds {_bytes(max(0, info.file_size - offset))}")
    with archive.open(info) as member:
        member.seek(offset)
        data = bytearray(nbytes)
        if member.readinto(data) != nbytes:
            raise PolicyFileError(f"{path}: unsafe or corrupt npz content: array {name!r} is cut short")
    return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")


def _read_pt(path: Path) -> tuple[str, dict[str, np.ndarray], dict[str, str]]:
    import pickle

    import torch
    _check_pt_members(path)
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
        if not isinstance(value, torch.Tensor) or value.layout != torch.strided:
            kind = type(value).__name__ if not isinstance(value, torch.Tensor) else f"{value.layout} tensor"
            raise PolicyFileError(f"{path}: array {name!r} is a {kind}, expected a dense tensor")
        nbytes = value.numel() * value.element_size()
        if nbytes > MAX_ARRAY_BYTES:
            raise PolicyFileError(f"{path}: array {name!r} holds {_bytes(nbytes)}, over the "
                                  f"{_bytes(MAX_ARRAY_BYTES)} cap per array")
        arrays[name] = value.numpy()
    return str(content["schema"]), _float_arrays(path, arrays), {str(k): str(v) for k, v in content["meta"].items()}


def _check_pt_members(path: Path) -> None:
    """A torch file is a zip whose members are the pickle and one per tensor storage: the sizes
    its directory declares are what `torch.load` allocates, so they are checked first."""
    if not zipfile.is_zipfile(path):
        raise PolicyFileError(f"{path}: not a readable torch file (truncated, wrong or unsafe?): "
                              "no zip directory")
    try:
        with zipfile.ZipFile(path) as archive:
            sizes = {info.filename: info.file_size for info in archive.infolist()}
    except (zipfile.BadZipFile, OSError) as err:
        raise PolicyFileError(f"{path}: not a readable torch file (truncated, wrong or unsafe?): {err}") from None
    for name, size in sizes.items():
        if size > MAX_ARRAY_BYTES:
            raise PolicyFileError(f"{path}: entry {name!r} declares {_bytes(size)}, over the "
                                  f"{_bytes(MAX_ARRAY_BYTES)} cap per array")
    if sum(sizes.values()) > MAX_FILE_BYTES:
        raise PolicyFileError(f"{path}: entries declaring {_bytes(sum(sizes.values()))} in all, over the "
                              f"{_bytes(MAX_FILE_BYTES)} cap per file")


def _bytes(n: int) -> str:
    """A byte count for a message: exact, and in MiB or GB where that reads better."""
    if n >= 10**9:
        return f"{n} bytes ({n / 10**9:.1f} GB)"
    if n >= 2**20:
        return f"{n} bytes ({n / 2**20:.0f} MiB)"
    return f"{n} bytes"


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
