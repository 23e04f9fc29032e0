"""Controller benchmarks (issue 4): prints figures, asserts nothing.

1. realtime, real sim node (100 Hz publish) + policy node (20 Hz) as processes,
   measured by a listener node: achieved command rate, period jitter
   |period - 50 ms| and sensor-to-command latency (command receipt minus the
   stamp of the newest joint_states frame received before it; one system clock),
   p50/p99; plus the node's own tick figures from /diagnostics. Run with the
   ticks phase-locked to the sim's frames (default) and, side by side, with a
   free-running timer (``sync_to_frames:=false``).
2. lockstep, real sim node (rotation scene, dx = 100, du = 40): ticks/s through
   the graph and the node's per-frame overhead (last message of a frame in ->
   command out); and the same code path in-process without DDS.
3. NN policy (6 x 150 ReLU, full state) inference time per tick.

With ``--contention N`` the realtime episodes run again beside N busy processes that this script
starts and stops itself (a pure-Python spin each, as other work on a shared control PC would be):
phase-locked once per realtime setting of the nodes (`REALTIME_MODES`: none, SCHED_FIFO, a core
each, collection between ticks, all three), then free-running. Idle, the phase-locked episode
also runs under SCHED_FIFO, and the lockstep graph under all three settings.

Usage: source env.sh && python bench/bench_policy.py [--realtime-s 20] [--contention 2]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "policy")]

import rosgraph  # noqa: E402
from adroit_msgs_py import names, qos, realtime, sensors  # noqa: E402
from adroit_msgs_py.layout import HAND, HAND_OBJECT  # noqa: E402
from adroit_msgs_py.stamps import from_time_msg  # noqa: E402
from adroit_policy_node.factory import build_controller  # noqa: E402
from adroit_policy_node.episode import EpisodeConfig, EpisodeRunner  # noqa: E402
from graph_helpers import call, get_param, latest_status, module_domain_id, run_episode  # noqa: E402
from policy_factories import random_frame, random_lg  # noqa: E402
from results import recorded


def pct(values, qs=(50, 99)) -> str:
    v = np.percentile(np.asarray(values) * 1e3, qs)
    return " / ".join(f"{x:.3f}" for x in v) + " ms"


def node_status(ros, diagnostics) -> dict:
    assert rosgraph.wait_for(lambda: latest_status(diagnostics, "/adroit/policy") is not None, 10)
    return latest_status(diagnostics, "/adroit/policy")


FIFO = {realtime.PARAM_PRIORITY: 50}
GC = {realtime.PARAM_GC: realtime.GC_BETWEEN_TICKS}
REALTIME_MODES = {
    "as started": ({}, {}),
    "SCHED_FIFO 50": (FIFO, FIFO),
    "cores: sim 0, controller 1": ({realtime.PARAM_CPUS: [0]}, {realtime.PARAM_CPUS: [1]}),
    "gc between ticks": (GC, GC),
    "all three": ({**FIFO, **GC, realtime.PARAM_CPUS: [0]}, {**FIFO, **GC, realtime.PARAM_CPUS: [1]}),
}
"""The realtime settings (`adroit_msgs_py.realtime`) of (the sim, the controller), one by one."""


@contextlib.contextmanager
def measuring_priority(priority: int):
    """This process (the listener that times the commands) at the nodes' priority while they run:
    a listener starved by the busy processes would time its own delays, not the nodes'."""
    settings = realtime.RealtimeSettings(priority=priority)
    if priority:
        settings.apply()
    try:
        yield
    finally:
        if priority:
            realtime.normal_scheduler()


def bench_realtime(duration_s: float, sync: bool = True, mode: str = "as started") -> None:
    """One realtime episode of the sim and controller nodes with the realtime.* parameters of
    `REALTIME_MODES[mode]`, timed by a listener in this process."""
    sim_settings, policy_settings = REALTIME_MODES[mode]
    domain = module_domain_id()
    procs = [rosgraph.NodeProcess("adroit_sim_node", "sim", domain, params={"timing": "realtime", **sim_settings}),
             rosgraph.NodeProcess("adroit_policy_node", "policy", domain, params={
                 "timing": "realtime", "state_layout": "hand", "episode.ticks": int(duration_s * 20),
                 "episode.noise_scale": 0.0, "max_sensor_age_s": 0.5, "sync_to_frames": sync, **policy_settings})]
    with measuring_priority(policy_settings.get(realtime.PARAM_PRIORITY, 0)):
        measured = _realtime_episode(domain, procs, duration_s)
    report_realtime(*measured, sync)


def _realtime_episode(domain: int, procs: list, duration_s: float):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    ros = rosgraph.TestNode(domain)
    joint_times: list[tuple[float, int]] = []
    command_times: list[float] = []
    ros.node.create_subscription(JointState, names.JOINT_STATES,
                                 lambda m: joint_times.append((time.time(), from_time_msg(m.header.stamp))),
                                 qos.SENSOR_SUB)
    ros.node.create_subscription(Float64MultiArray, names.VALVE_COMMANDS,
                                 lambda m: command_times.append(time.time()), qos.COMMAND)
    diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
    try:
        pub = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
        policy = random_lg(np.random.default_rng(0), int(duration_s * 20), HAND.dim, version=1)
        pub.publish(policy.to_msg())
        assert rosgraph.wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 1, 30)
        call(ros, Trigger, names.RESET, Trigger.Request())
        time.sleep(1.5)
        # Beside busy processes, DDS can take seconds to match the sim's topics to the controller:
        # start the episode once the controller's status no longer says its sensors are stale.
        assert rosgraph.wait_for(lambda: "stale" not in node_status(ros, diagnostics)["_message"], 60)
        before = node_status(ros, diagnostics)
        joint_times.clear()
        command_times.clear()
        ok, summary = run_episode(ros, timeout=duration_s + 30)
        time.sleep(1.5)
        status = node_status(ros, diagnostics)
        for key in ("stale_ticks", "synced_ticks", "fallback_ticks"):
            status[key] = int(status.get(key, 0)) - int(before.get(key, 0))
    finally:
        ros.close()
        for p in procs:
            p.stop()
    return ok, summary, joint_times, command_times, status


def report_realtime(ok, summary, joint_times, command_times, status, sync) -> None:
    t = np.array(command_times)
    periods = np.diff(t)
    stamps = np.array(joint_times)
    latency = []
    for tc in t:
        i = np.searchsorted(stamps[:, 0], tc) - 1
        if i >= 0:
            latency.append(tc - stamps[i, 1] / 1e9)
    kind = "ticks phase-locked to frames" if sync else "free-running timer"
    print(f"realtime episode ({kind}): ok={ok} ticks={summary['ticks']} fault={summary['fault']}")
    print(f"  achieved rate            {(len(t) - 1) / (t[-1] - t[0]):.3f} Hz over {t[-1] - t[0]:.1f} s "
          f"({len(t)} commands)")
    print(f"  period p50 / p99         {pct(periods)}")
    print(f"  jitter |T-50ms| p50/p99  {pct(np.abs(periods - 0.05))}")
    print(f"  sensor-to-command p50/p99 {pct(latency)}  (listener: command receipt - newest frame stamp)")
    print(f"  over the episode: stale ticks (no frame for 0.5 s) {status['stale_ticks']}, "
          f"ticks on a frame {status['synced_ticks']}, fallback ticks {status['fallback_ticks']}")
    print(f"  node: tick compute p50/p99 {status.get('compute_p50_ms')} / {status.get('compute_p99_ms')} ms, "
          f"data age at tick p50/p99 {status.get('age_p50_ms')} / {status.get('age_p99_ms')} ms, "
          f"timer period p50/p99 {status.get('period_p50_ms')} / {status.get('period_p99_ms')} ms")
    print(f"  node's realtime settings: {status.get('realtime')}")


def lockstep_graph_episodes(ticks: int, episodes: int, mode: str = "as started") -> tuple[list[float], dict, dict]:
    """Lockstep rotation episodes (a random linear-Gaussian policy) through a real sim node and
    controller node, with the realtime.* parameters of `REALTIME_MODES[mode]`: each episode's
    wall time, s, and the controller's and the sim's last /diagnostics status."""
    sim_settings, policy_settings = REALTIME_MODES[mode]
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    domain = module_domain_id()
    procs = [rosgraph.NodeProcess("adroit_sim_node", "sim", domain, params={
                 "timing": "lockstep", "scene": "rotation", **sim_settings}),
             rosgraph.NodeProcess("adroit_policy_node", "policy", domain, params={
                 "timing": "lockstep", "state_layout": "hand_object", "episode.ticks": ticks, **policy_settings})]
    ros = rosgraph.TestNode(domain)
    diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
    try:
        pub = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
        pub.publish(random_lg(np.random.default_rng(1), ticks, HAND_OBJECT.dim, version=1).to_msg())
        assert rosgraph.wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 1, 30)
        walls = []
        for _ in range(episodes):
            call(ros, Trigger, names.RESET, Trigger.Request())
            ok, summary = run_episode(ros)
            assert ok, summary
            walls.append(summary["wall_s"])
        time.sleep(1.5)
        status = node_status(ros, diagnostics)
        sim_status = latest_status(diagnostics, "/adroit/sim: hand driver")
    finally:
        ros.close()
        for p in procs:
            p.stop()
    return walls, status, sim_status


def bench_lockstep_graph(ticks: int = 100, episodes: int = 5, mode: str = "as started") -> None:
    with measuring_priority(REALTIME_MODES[mode][1].get(realtime.PARAM_PRIORITY, 0)):
        walls, status, _ = lockstep_graph_episodes(ticks, episodes, mode)
    wall = float(np.median(walls))
    print(f"lockstep graph (rotation, dx=100, du=40, T={ticks}), realtime settings {mode}: {ticks / wall:.0f} ticks/s, "
          f"episode {wall:.3f} s = {ticks * 0.05 / wall:.1f}x real time (median of {episodes})")
    print(f"  node per-frame overhead p50/p99 {status.get('compute_p50_ms')} / {status.get('compute_p99_ms')} ms "
          f"(last message of a frame in -> command published)")


def bench_lockstep_inprocess(n: int = 2000) -> None:
    """The node's per-frame code path without DDS: decode 6 messages, assemble x, act, encode."""
    from adroit_policy_node.frames import FrameAssembler
    from adroit_policy_node.policy_node import STREAM_DECODERS

    rng = np.random.default_rng(2)
    policy = random_lg(rng, n, HAND_OBJECT.dim)
    runner = EpisodeRunner(build_controller(policy, HAND_OBJECT), EpisodeConfig(ticks=n, noise_seed=1), "b")
    msgs = frame_messages(rng)
    assembler = FrameAssembler(HAND_OBJECT)
    times = []
    for t in range(n):
        start = time.perf_counter()
        frame = None
        for stream, msg in msgs.items():
            msg.header.stamp.nanosec = t
            stamp, values = STREAM_DECODERS[stream][1](msg)
            frame = assembler.add(stream, stamp, values, 0.0) or frame
        sensors.valves_to_msg(runner.act(frame))
        times.append(time.perf_counter() - start)
    print(f"lockstep per-tick controller code, in-process (dx=100, du=40, noise on): p50/p99 {pct(times)}")


def frame_messages(rng) -> dict:
    """One message per stream of a hand_object frame, from the contract's codecs."""
    stamp = 0
    return {
        names.JOINT_STATES: sensors.JOINTS.to_msg(stamp, position=rng.normal(size=24), velocity=rng.normal(size=24),
                                                  effort=rng.normal(size=24)),
        names.CYLINDER_STATES: sensors.CYLINDERS.to_msg(stamp, position=rng.uniform(0, 500, 40),
                                                        velocity=rng.normal(size=40), effort=rng.uniform(0, 40, 40)),
        names.TACTILE_STATES: sensors.TACTILE.to_msg(stamp, effort=rng.uniform(0, 1, 21)),
        names.MOCAP_MARKERS: sensors.markers_to_msg(stamp, rng.normal(size=(2, 3))),
        names.MOCAP_OBJECT_POSE: sensors.pose_to_msg(stamp, rng.normal(size=3), np.array([1.0, 0, 0, 0])),
        names.MOCAP_OBJECT_TWIST: sensors.twist_to_msg(stamp, rng.normal(size=3), rng.normal(size=3)),
    }


def bench_nn(n: int = 2000) -> None:
    import torch

    from adroit_policy_node.nn_policy import build_mlp, policy_from_module

    torch.set_num_threads(1)  # as the node does
    policy = policy_from_module(build_mlp(HAND_OBJECT.dim, 40), np.zeros(100), np.ones(100), "full_state")
    controller = build_controller(policy, HAND_OBJECT)
    frame = random_frame(np.random.default_rng(3), HAND_OBJECT)
    times = []
    for _ in range(n):
        start = time.perf_counter()
        controller.mean(0, frame.x, frame.observations)
        times.append(time.perf_counter() - start)
    print(f"NN policy 6x150 ReLU (full state, float64, 1 thread) inference per tick: p50/p99 {pct(times)}")


def busy_processes(n: int) -> list:
    """`n` processes that spin a core each until killed."""
    import subprocess

    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realtime-s", type=float, default=20.0, help="length of the realtime episode (s)")
    parser.add_argument("--contention", type=int, default=0, metavar="N",
                        help="also run the realtime episodes beside N busy processes (default 0: idle only)")
    args = parser.parse_args()
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    bench_nn()
    bench_lockstep_inprocess()
    bench_lockstep_graph()
    bench_lockstep_graph(mode="all three")
    bench_realtime(args.realtime_s, sync=True)
    bench_realtime(args.realtime_s, sync=True, mode="SCHED_FIFO 50")
    bench_realtime(args.realtime_s, sync=False)  # side by side: what the phase lock removes
    if args.contention > 0:
        busy = busy_processes(args.contention)
        try:
            print(f"== beside {args.contention} busy processes")
            for mode in REALTIME_MODES:
                print(f"-- realtime settings: {mode}")
                bench_realtime(args.realtime_s, sync=True, mode=mode)
            bench_realtime(args.realtime_s, sync=False)
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()


if __name__ == "__main__":
    with recorded("bench_policy"):
        main()
