"""Policy payloads round-trip through messages and files; bad ones are refused by name."""

from __future__ import annotations

import time
import tracemalloc
import zipfile

import numpy as np
import pytest
import torch

from adroit_msgs_py import bundle
from adroit_msgs_py.payloads import LinearGaussianPolicy, Sample
from adroit_msgs_py.policy_payloads import (
    NearestNeighborPolicySet,
    NeuralNetworkPolicy,
    decode_policy,
)
from adroit_policy_node import policy_files
from adroit_policy_node.policy_files import PolicyFileError, load_policy, save_policy
from policy_factories import random_lg, random_nn, random_set

KINDS = ("lg", "nn", "set")


def make(kind: str):
    rng = np.random.default_rng(0)
    if kind == "lg":
        return random_lg(rng, 6, 100, nominal=True)
    if kind == "nn":
        return random_nn(rng, 109, selector="proprio_touch")
    return random_set(rng, 3, 4, 100)


def assert_same(a, b) -> None:
    assert type(a) is type(b) and a.version == b.version
    if isinstance(a, LinearGaussianPolicy):
        for name in ("K", "k", "chol", "x_nominal", "u_nominal"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.dt == b.dt
    elif isinstance(a, NeuralNetworkPolicy):
        for wa, wb in zip(a.weights + a.biases, b.weights + b.biases, strict=True):
            np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(a.input_mean, b.input_mean)
        np.testing.assert_array_equal(a.input_std, b.input_std)
        np.testing.assert_array_equal(a.chol, b.chol)
        assert a.selector == b.selector
    else:
        np.testing.assert_array_equal(a.keys, b.keys)
        assert a.key_segments == b.key_segments
        for pa, pb in zip(a.policies, b.policies, strict=True):
            assert_same(pa, pb)


@pytest.mark.parametrize("kind", KINDS)
def test_policies_round_trip_through_messages(kind):
    policy = make(kind)
    assert_same(decode_policy(policy.to_msg()), policy)
    assert_same(type(policy).from_msg(policy.to_msg()), policy)


@pytest.mark.parametrize("suffix", [".npz", ".pt"])
@pytest.mark.parametrize("kind", KINDS)
def test_policies_round_trip_through_files(kind, suffix, tmp_path):
    policy = make(kind)
    path = save_policy(tmp_path / f"p{suffix}", policy)
    assert path.exists() and path.suffix == suffix
    assert_same(load_policy(path), policy)


def test_decode_policy_refuses_unknown_and_non_policy_schemas():
    with pytest.raises(ValueError, match="unknown policy schema 'Sample/1'"):
        decode_policy(Sample(np.zeros((2, 3)), np.zeros((1, 2)), np.zeros(2), "s").to_msg())
    msg = make("lg").to_msg()
    msg.layout.dim[0].label = "schema=LinearGaussianPolicy/2"
    with pytest.raises(ValueError, match="unknown policy schema 'LinearGaussianPolicy/2'"):
        decode_policy(msg)
    msg.layout.dim = []
    with pytest.raises(ValueError, match="schema"):
        decode_policy(msg)


def test_payloads_refuse_inconsistent_content():
    rng = np.random.default_rng(1)
    nn = random_nn(rng, 10)
    with pytest.raises(ValueError, match=r"W1: expected 16 inputs \(outputs of W0\), got 10"):
        NeuralNetworkPolicy(weights=(nn.weights[0], nn.weights[0]), biases=(nn.biases[0], nn.biases[0]),
                            input_mean=nn.input_mean, input_std=nn.input_std)
    with pytest.raises(ValueError, match="input_std: expected positive"):
        NeuralNetworkPolicy(nn.weights, nn.biases, nn.input_mean, np.zeros(10))
    with pytest.raises(ValueError, match="selector: expected one of"):
        NeuralNetworkPolicy(nn.weights, nn.biases, nn.input_mean, nn.input_std, selector="eyes")
    a, b = random_lg(rng, 3, 88), random_lg(rng, 4, 88)
    with pytest.raises(ValueError, match=r"policies\[1\]: expected K \(3, 40, 88\)"):
        NearestNeighborPolicySet((a, b), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"keys: expected \(2, key_dim > 0\)"):
        NearestNeighborPolicySet((a, a), np.zeros((3, 3)))
    msg = nn.to_msg()
    msg.layout.dim = [d for d in msg.layout.dim if not d.label.startswith("meta:activation")]
    with pytest.raises(ValueError, match="activation"):
        NeuralNetworkPolicy.from_msg(msg)


def test_truncated_file_is_refused(tmp_path):
    for suffix in (".npz", ".pt"):
        path = save_policy(tmp_path / f"p{suffix}", make("nn"))
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        with pytest.raises(PolicyFileError, match=f"{path}: not a readable"):
            load_policy(path)


def test_wrong_files_are_refused(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not a policy")
    with pytest.raises(PolicyFileError, match="not a readable npz archive"):
        load_policy(text)
    plain = tmp_path / "plain.npz"
    np.savez(plain, K=np.zeros(3))
    with pytest.raises(PolicyFileError, match=r"not a policy file, missing entries \['__format__'"):
        load_policy(plain)
    tensors = tmp_path / "weights.pt"
    torch.save({"w": torch.zeros(3)}, tensors)
    with pytest.raises(PolicyFileError, match="not a policy file, expected keys"):
        load_policy(tensors)
    with pytest.raises(PolicyFileError, match="unsupported suffix '.json'"):
        load_policy(tmp_path / "p.json")
    with pytest.raises(PolicyFileError, match="no such file"):
        load_policy(tmp_path / "missing.npz")


def test_unsafe_pickled_content_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": "adroit_policy_file/1", "schema": "LinearGaussianPolicy/1", "meta": {},
                "arrays": {"K": object()}}, path)
    with pytest.raises(PolicyFileError, match="not a readable torch file"):
        load_policy(path)
    npz = tmp_path / "evil.npz"
    np.savez(npz, __format__=np.array("adroit_policy_file/1"), __schema__=np.array("x"),
             __meta__=np.array([], dtype=str), K=np.array([object()], dtype=object))
    with pytest.raises(PolicyFileError, match="unsafe or corrupt npz"):
        load_policy(npz)


def _rewrite_npz(src, dst, **changes):
    with np.load(src, allow_pickle=False) as data:
        content = {name: data[name] for name in data.files}
    content.update(changes)
    content = {k: v for k, v in content.items() if v is not None}
    np.savez(dst, **content)


def test_mismatched_files_name_the_problem(tmp_path):
    good = save_policy(tmp_path / "good.npz", make("lg"))
    cases = {
        "format": ({"__format__": np.array("adroit_policy_file/9")}, "file format 'adroit_policy_file/9'"),
        "schema": ({"__schema__": np.array("LinearGaussianPolicy/7")}, "unknown policy schema"),
        "shape": ({"k": np.zeros((5, 40))}, r"k: expected shape \(6, 40\)"),
        "missing": ({"chol": None}, r"missing field\(s\) \['chol'\]"),
        "extra": ({"gains": np.zeros(2)}, r"unknown field\(s\) \['gains'\]"),
        "nan": ({"k": np.full((6, 40), np.nan)}, "k: non-finite values"),
        "dtype": ({"k": np.zeros((6, 40), dtype=np.float32)}, r"arrays \['k'\] are not float64"),
        "meta": ({"__meta__": np.array(["dt=0.05"])}, "missing 'version'"),
    }
    for name, (change, message) in cases.items():
        bad = tmp_path / f"{name}.npz"
        _rewrite_npz(good, bad, **change)
        with pytest.raises(PolicyFileError, match=message):
            load_policy(bad)


def test_a_file_is_a_zip_archive_readable_without_this_package(tmp_path):
    path = save_policy(tmp_path / "p.npz", make("set"))
    assert zipfile.is_zipfile(path)
    with np.load(path, allow_pickle=False) as data:
        assert str(data["__schema__"]) == "NearestNeighborPolicySet/1"
        assert data["K"].shape == (3, 4, 40, 100)
    arrays, meta = bundle.decode(make("set").to_msg(), "NearestNeighborPolicySet/1")
    assert meta["key_segments"] == "obj_rot"


LEGACY_SET_SCHEMA = "NearestNeighbourPolicySet/1"
"""The schema label policy-set files and messages carried before the American spelling."""


def test_a_policy_set_message_with_the_earlier_schema_spelling_still_decodes():
    policy = make("set")
    msg = policy.to_msg()
    assert msg.layout.dim[0].label == "schema=NearestNeighborPolicySet/1"
    msg.layout.dim[0].label = "schema=" + LEGACY_SET_SCHEMA
    assert_same(decode_policy(msg), policy)
    assert_same(NearestNeighborPolicySet.from_msg(msg), policy)


@pytest.mark.parametrize("suffix", [".npz", ".pt"])
def test_a_policy_set_file_with_the_earlier_schema_spelling_still_loads(suffix, tmp_path):
    policy = make("set")
    path = save_policy(tmp_path / f"new{suffix}", policy)
    old = tmp_path / f"old{suffix}"
    if suffix == ".npz":
        _rewrite_npz(path, old, __schema__=np.array(LEGACY_SET_SCHEMA))
    else:
        content = torch.load(path, weights_only=True)
        torch.save({**content, "schema": LEGACY_SET_SCHEMA}, old)
    assert_same(load_policy(old), policy)
    save_policy(path, load_policy(old))  # re-saved with today's spelling
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            assert str(data["__schema__"]) == "NearestNeighborPolicySet/1"


# --- sizes checked before allocating ---------------------------------------------------------


def _npz_with_member(src, dst, name: str, member: bytes) -> None:
    """`src`'s entries (a real policy file) plus `name` (.npy bytes written as they are, stored)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename != f"{name}.npy":
                zout.writestr(info, zin.read(info))
        zout.writestr(f"{name}.npy", member)


def _npy_header(shape: tuple, dtype=np.float64) -> bytes:
    import io
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
                                               "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_an_npz_declaring_a_huge_array_is_refused_before_allocating_it(tmp_path):
    good = save_policy(tmp_path / "good.npz", make("lg"))
    bad = tmp_path / "huge.npz"
    # 1.6 MB on disk, a header declaring 200 M float64 (1.6 GB): np.load would allocate all of it.
    _npz_with_member(good, bad, "K", _npy_header((200_000_000,)) + bytes(1_600_000))
    tracemalloc.start()
    start = time.monotonic()
    try:
        with pytest.raises(PolicyFileError) as err:
            load_policy(bad)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.monotonic() - start < 2.0
    assert peak < 16 * 2**20, f"peak {peak} bytes"
    assert str(err.value) == (f"{bad}: array 'K' declares shape (200000000,) float64, 1600000000 bytes (1.6 GB), "
                              "over the 268435456 bytes (256 MiB) cap per array")


def test_an_npz_whose_arrays_are_too_many_or_cut_short_is_refused_by_name(tmp_path, monkeypatch):
    good = save_policy(tmp_path / "good.npz", make("lg"))
    short = tmp_path / "short.npz"
    _npz_with_member(good, short, "k", _npy_header((6, 40)) + bytes(100))
    with pytest.raises(PolicyFileError, match=r"array 'k' declares 1920 bytes, its entry holds 100 bytes"):
        load_policy(short)
    ints = tmp_path / "ints.npz"
    _npz_with_member(good, ints, "__format__", _npy_header((), np.int64) + bytes(8))
    with pytest.raises(PolicyFileError, match="entry '__format__' has dtype int64, expected a string"):
        load_policy(ints)
    zeros = tmp_path / "zeros.npz"  # a few KiB on disk, 3.2 MB declared
    np.savez_compressed(zeros, __format__=np.array(policy_files.FILE_FORMAT), __schema__=np.array("x"),
                        __meta__=np.array([], dtype=str), K=np.zeros((400, 1000)))
    monkeypatch.setattr(policy_files, "MAX_FILE_BYTES", 2**20)
    with pytest.raises(PolicyFileError, match=r"arrays declaring 3200\d+ bytes \(3 MiB\) in all, over the 1048576 bytes"):
        load_policy(zeros)


def test_a_file_over_the_cap_is_refused_unread(tmp_path, monkeypatch):
    path = save_policy(tmp_path / "p.npz", make("lg"))
    monkeypatch.setattr(policy_files, "MAX_FILE_BYTES", 1000)
    with pytest.raises(PolicyFileError, match=rf"{path}: \d+ bytes, over the 1000 bytes cap on policy files"):
        load_policy(path)


def test_a_pt_file_is_checked_before_and_after_torch_load(tmp_path, monkeypatch):
    path = save_policy(tmp_path / "p.pt", make("nn"))
    monkeypatch.setattr(policy_files, "MAX_ARRAY_BYTES", 1000)
    with pytest.raises(PolicyFileError, match=r"entry '.*/data/\d+' declares \d+ bytes, over the 1000 bytes cap"):
        load_policy(path)
    monkeypatch.undo()
    sparse = tmp_path / "sparse.pt"
    content = torch.load(path, weights_only=True)
    content["arrays"]["W0"] = content["arrays"]["W0"].to_sparse()
    torch.save(content, sparse)
    with pytest.raises(PolicyFileError, match="array 'W0' is a torch.sparse_coo tensor, expected a dense tensor"):
        load_policy(sparse)
