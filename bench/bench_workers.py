"""Episodes per second collected through the ROS graph with 1 and 2 workers (lockstep).

Each worker is a sim + controller pair of real processes in its own namespace;
the learner's `RosSampleSource` runs in this process and collects from all
workers concurrently, exactly as `adroit learn` does. Prints the figures; no
assertions. Run: `source env.sh && python bench/bench_workers.py [--episodes 20]`.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import MultiThreadedExecutor

from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_learner_node.learn import start_workers
from adroit_learner_node.launcher import Graph, worker_namespaces
from adroit_learner_node.sample_source import EpisodeRequest, RosSampleSource
from adroit_learner_node.tasks.positioning import positioning
from results import recorded


def measure(workers: int, episodes: int, log_dir: Path) -> float:
    task = positioning()
    T, dx = task.horizon, task.layout.dim
    policy = LinearGaussianPolicy(K=np.zeros((T, 40, dx)), k=np.zeros((T, 40)),
                                  chol=np.tile(0.3 * np.eye(40), (T, 1, 1)), dt=0.05, version=1)
    with Graph(log_dir / f"w{workers}") as graph:
        namespaces = worker_namespaces(workers)
        start_workers(graph, task, namespaces)
        rclpy.init()
        node = rclpy.create_node("bench_workers")
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        source = RosSampleSource(node, namespaces)
        source.wait_ready()
        source.collect(policy, [EpisodeRequest(noise_seed=0)] * workers)  # warm up every worker
        requests = [EpisodeRequest(noise_seed=i, init_seed=i) for i in range(episodes)]
        start = time.perf_counter()
        results = source.collect(policy, requests)
        wall = time.perf_counter() - start
        failed = [r for r in results if isinstance(r, Exception)]
        source.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        raise RuntimeError(f"{len(failed)} episodes failed: {failed[0]}")
    return episodes / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    T = positioning().horizon
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"{args.episodes} positioning episodes of {T} ticks ({T * 0.05:.1f} s simulated)")
    with tempfile.TemporaryDirectory() as tmp:
        rates = {w: measure(w, args.episodes, Path(tmp)) for w in (1, 2)}
    for w, rate in rates.items():
        print(f"workers={w}: {rate:.2f} episodes/s, {rate * T * 0.05:.1f}x real time")
    print(f"speed-up with 2 workers: x{rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    with recorded("bench_workers"):
        main()
