"""Studies on a Ray cluster: a local head on 127.0.0.1 runs evaluation trials and a reduced
generalization study as Ray tasks, with the same results as the local process pool."""

from __future__ import annotations

import json
import os
import secrets
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

RAY = Path(sys.prefix) / "bin" / "ray"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head(tmp_path_factory):
    """A one-machine Ray cluster (2 CPUs) on 127.0.0.1 with its own authentication token; its address."""
    if not RAY.exists():
        pytest.fail(f"{RAY} is missing: make setup installs Ray")
    token = tmp_path_factory.mktemp("ray") / "auth_token"
    token.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token)}
    port = free_port()
    started = subprocess.run([str(RAY), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                              "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats"],
                             env=env, capture_output=True, text=True, timeout=120)
    assert started.returncode == 0, started.stdout[-2000:] + started.stderr[-2000:]
    mp = pytest.MonkeyPatch()
    mp.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    yield f"127.0.0.1:{port}"
    mp.undo()
    import ray

    if ray.is_initialized():
        ray.shutdown()
    subprocess.run([str(RAY), "stop", "--force"], env=env, capture_output=True, timeout=120)


def reduced_study(out: Path, **changes):
    """The smallest study of the default code path (as test_generalize_study's `reduced`)."""
    from adroit_learner_node.generalize.settings import NETWORKS, StudySettings

    nets = tuple(replace(n, hidden_layers=2, width=16) for n in NETWORKS)
    return StudySettings(out=out, conditions=2, span_deg=30.0, iterations=1, samples=2, trials=2, cv_trials=1,
                         nn_samples=2, horizon=30, networks=nets, max_epochs=2, workers=2, videos=0, **changes)


def _without_times(rows: list[dict], out: Path | None = None) -> list[dict]:
    """The rows without their wall times (and with file paths relative to the study's `out`)."""
    def local(v):
        return v.replace(str(out), "OUT") if out is not None and isinstance(v, str) else v
    return [{k: local(v) for k, v in r.items() if not k.endswith("wall_s")} for r in rows]


@pytest.mark.slow
def test_evaluation_trials_on_the_cluster_match_the_local_pool(tmp_path, ray_head):
    from adroit_learner_node.cli import main
    from adroit_msgs_py.layout import ACTION_DIM, HAND_OBJECT
    from adroit_msgs_py.payloads import LinearGaussianPolicy
    from adroit_msgs_py.timing import CONTROL_PERIOD_S
    from adroit_policy_node.policy_files import save_policy

    T, dx = 20, HAND_OBJECT.dim
    still = LinearGaussianPolicy(K=np.zeros((T, ACTION_DIM, dx)), k=np.zeros((T, ACTION_DIM)),
                                 chol=np.tile(1e-3 * np.eye(ACTION_DIM), (T, 1, 1)), dt=CONTROL_PERIOD_S)
    policy = save_policy(tmp_path / "still.npz", still)
    common = ["evaluate", str(policy), "--task", "rotation", "--variant", "ccw", "--trials", "4"]
    assert main([*common, "--workers", "2", "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--cluster", ray_head, "--out", str(tmp_path / "cluster")]) == 0
    rows = {where: [json.loads(line) for line in (tmp_path / where / "trials.jsonl").read_text().splitlines()]
            for where in ("local", "cluster")}
    assert len(rows["cluster"]) == 4
    assert _without_times(rows["cluster"]) == _without_times(rows["local"])


@pytest.mark.slow
def test_a_reduced_study_on_the_cluster_matches_the_local_pool(tmp_path, ray_head):
    from adroit_learner_node.generalize.study import Study

    local = reduced_study(tmp_path / "local")
    on_cluster = reduced_study(tmp_path / "cluster", cluster=ray_head)
    summaries = {"local": Study(local).run(), "cluster": Study(on_cluster).run()}
    keys = [k for k in summaries["local"] if k.endswith("_success") and isinstance(summaries["local"][k], float)]
    assert keys and all(summaries["cluster"][k] == summaries["local"][k] for k in keys)
    for group in sorted(p.relative_to(local.out) for p in (local.out / "evals").rglob("*.jsonl")):
        rows = [[json.loads(r) for r in (s.out / group).read_text().splitlines()] for s in (local, on_cluster)]
        assert _without_times(rows[1], on_cluster.out) == _without_times(rows[0], local.out), group
    for name in ("c00", "c01"):  # the local policies: learned alike, as Ray tasks
        a, b = (np.load(s.out / "conditions" / name / "local.npz") for s in (local, on_cluster))
        assert all(np.array_equal(a[k], b[k]) for k in a.files), name


def test_no_cluster_means_the_local_pool_and_an_empty_address_is_refused(monkeypatch):
    from adroit_learner_node.cluster import ADDRESS_VAR, cluster_address

    monkeypatch.delenv(ADDRESS_VAR, raising=False)
    assert cluster_address(None) is None
    monkeypatch.setenv(ADDRESS_VAR, "10.0.0.5:6379")
    assert cluster_address(None) == "10.0.0.5:6379" and cluster_address("127.0.0.1:1") == "127.0.0.1:1"
    with pytest.raises(ValueError, match="--cluster"):
        cluster_address(" ")
