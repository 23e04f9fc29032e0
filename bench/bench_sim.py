"""Benchmarks of the simulated hand (prints figures; no assertions on time).

1. One physics step inside the MuJoCo driver vs a bare mj_step of the same compiled model,
   for each pneumatics law: the default's line first, then the other's, measured in turn.
2. Real-time factor of a 5 s lockstep episode through real ROS processes (sim process +
   a trivial zero-command controller answering each complete frame).
3. Realtime mode: publish rate and period jitter of joint_states.

Run: ``source env.sh && python bench/bench_sim.py``
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from adroit_msgs_py import names, qos, sensors  # noqa: E402
from adroit_msgs_py.stamps import from_time_msg  # noqa: E402
from adroit_sim_node import scenes  # noqa: E402
from adroit_sim_node.driver import DriverConfig  # noqa: E402
from adroit_msgs_py.timing import STEPS_PER_PERIOD  # noqa: E402
from adroit_sim_node.mujoco_driver import MujocoDriver  # noqa: E402
from adroit_sim_node.pneumatics import DEFAULT_PNEUMATICS_MODEL, PNEUMATICS_MODELS, PneumaticsConfig  # noqa: E402
from results import recorded


def bench_step(scene: str, pneumatics_model: str = DEFAULT_PNEUMATICS_MODEL, periods: int = 4,
               pairs: int = 150) -> None:
    """Driver step vs bare mj_step on the same physics: same model, states and tendon forces.

    The driver holds closed valves. The bare loop starts each pair from the driver's state
    and holds its forces: as a constant ctrl (first-order law: the very same trajectory) or
    as the activations, the pressures, that closed valves keep (chamber law: the same compiled
    actuators, without the compression). Under the chamber law the driver's forces follow the
    pose, so a bare loop left to itself drifts to other states, with other numbers of active
    constraints and other costs; started afresh from the driver's state each pair, it stays
    within 0.2 s of it. The difference is the driver's own overhead (pneumatics, ctrl copy,
    checks). The chamber law's update runs in full with closed valves too: its cost does not
    depend on the commands.

    Timed as `pairs` interleaved pairs of short blocks (`periods` control periods of
    the driver, then as many bare steps), each pair giving one ratio: on a noisy
    2-core machine a single block's time moves by 10-20 % from one repeat to the
    next, more than the overhead measured, so the figure is the median ratio over
    the pairs, with its quartiles, and the per-step times are the medians too.
    """
    driver = MujocoDriver()
    driver.configure(DriverConfig(scene=scenes.scene_config(scene),
                                  pneumatics=PneumaticsConfig(model=pneumatics_model)))
    driver.activate()
    m = driver.hand.model
    bare = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_PHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    forces = driver.pneumatics.force_n()
    n = STEPS_PER_PERIOD
    zero = np.zeros(40)
    t_driver, t_bare = [], []
    for _ in range(pairs + 10):  # the first ten pairs warm up and are dropped
        mujoco.mj_getState(m, driver.data, state, spec)
        mujoco.mj_setState(m, bare, state, spec)
        if driver.pneumatics.follows_stroke:  # ctrl: the valves' targets; act (in the state): the pressures
            bare.ctrl[:] = driver.data.ctrl
        else:  # ctrl: the tendon forces
            bare.ctrl[driver.hand.actuator_ids] = forces
        t0 = time.perf_counter()
        for _ in range(periods):
            driver.write(zero)
            driver.step(n)
        t_driver.append((time.perf_counter() - t0) / (periods * n))
        t0 = time.perf_counter()
        for _ in range(periods * n):
            mujoco.mj_step(m, bare)
        t_bare.append((time.perf_counter() - t0) / (periods * n))
    td, tb = np.array(t_driver[10:]), np.array(t_bare[10:])
    q1, ratio, q3 = np.percentile(td / tb, [25, 50, 75])
    reads = 200
    t0 = time.perf_counter()
    for _ in range(reads):
        driver.read()
    t_read = (time.perf_counter() - t0) / reads
    law = "" if pneumatics_model == DEFAULT_PNEUMATICS_MODEL else f" {pneumatics_model}"
    print(f"[step{law}] {scene:12s} driver {np.median(td) * 1e3:.4f} ms/step, bare mj_step {np.median(tb) * 1e3:.4f} "
          f"ms/step, ratio {ratio:.2f} (median of {pairs} interleaved pairs, quartiles {q1:.2f}-{q3:.2f}); "
          f"read() {t_read * 1e3:.3f} ms/frame; one 50 ms period {(np.median(td) * n + t_read) * 1e3:.2f} ms")


def _controller(domain: int):
    import rclpy
    from sensor_msgs.msg import JointState

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_controller", namespace=names.DEFAULT_NAMESPACE, context=ctx)
    return rclpy, ctx, node, JointState


def bench_lockstep(seconds: float = 5.0) -> None:
    """Wall time of a `seconds` lockstep episode: reset, then one zero command per complete frame."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from rosgraph import NodeProcess, allocate_domain_id, wait_for

    domain = allocate_domain_id()
    proc = NodeProcess("adroit_sim_node", "sim", domain, params={"timing": "lockstep", "scene": "positioning"})
    rclpy, ctx, node, JointState = _controller(domain)
    try:
        ticks = round(seconds / 0.05)
        pub = node.create_publisher(Float64MultiArray, names.VALVE_COMMANDS, qos.LOCKSTEP)
        zero = sensors.valves_to_msg(np.zeros(40))
        seen: dict[int, int] = {}
        done = threading.Event()
        count = [0]

        def on_msg(msg):
            stamp = from_time_msg(msg.header.stamp)
            seen[stamp] = seen.get(stamp, 0) + 1
            if seen[stamp] == 3:  # joint, cylinder and tactile states of one frame
                if count[0] >= ticks:
                    done.set()
                    return
                count[0] += 1
                pub.publish(zero)

        subs = [node.create_subscription(JointState, t, on_msg, qos.LOCKSTEP)
                for t in (names.JOINT_STATES, names.CYLINDER_STATES, names.TACTILE_STATES)]
        client = node.create_client(Trigger, names.RESET)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        spin = threading.Thread(target=executor.spin, daemon=True)
        spin.start()
        assert client.wait_for_service(timeout_sec=30)
        assert wait_for(lambda: pub.get_subscription_count() > 0 and all(s.get_publisher_count() for s in subs), 30)
        for _ in range(2):  # warm-up episode, then the measured one
            seen.clear()
            count[0] = 0
            done.clear()
            t0 = time.perf_counter()
            future = client.call_async(Trigger.Request())
            assert done.wait(120), "episode did not finish"
            wall = time.perf_counter() - t0
            assert future.done()
        print(f"[lockstep] {ticks} ticks ({seconds:.1f} s sim) in {wall:.3f} s wall: real-time factor "
              f"{seconds / wall:.1f}x, {wall / ticks * 1e3:.2f} ms per tick (physics + ROS round trip)")
        executor.shutdown()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.stop()


def bench_realtime(seconds: float = 5.0) -> None:
    """Receive rate and period jitter of joint_states from a realtime sim at 100 Hz."""
    from rclpy.executors import SingleThreadedExecutor

    from rosgraph import NodeProcess, allocate_domain_id, wait_for

    domain = allocate_domain_id()
    proc = NodeProcess("adroit_sim_node", "sim", domain, params={"timing": "realtime", "command_timeout_s": 10.0})
    rclpy, ctx, node, JointState = _controller(domain)
    try:
        arrivals: list[float] = []
        stamps: list[int] = []

        def on_msg(msg):
            arrivals.append(time.monotonic())
            stamps.append(from_time_msg(msg.header.stamp))

        sub = node.create_subscription(JointState, names.JOINT_STATES, on_msg, qos.SENSOR_PUB)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        assert wait_for(lambda: len(arrivals) > 50, 30)
        arrivals.clear()
        stamps.clear()
        time.sleep(seconds)
        period = np.diff(arrivals) * 1e3
        stamp_period = np.diff(stamps) / 1e6
        print(f"[realtime] {len(arrivals) / seconds:.1f} Hz received (target 100); period p50 "
              f"{np.percentile(period, 50):.2f} ms, p99 {np.percentile(period, 99):.2f} ms, "
              f"std {period.std():.2f} ms; stamp period std {stamp_period.std():.2f} ms")
        executor.shutdown()
        del sub
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.stop()


def main() -> None:
    others = [m for m in PNEUMATICS_MODELS if m != DEFAULT_PNEUMATICS_MODEL]
    for scene in scenes.SCENES:
        for pneumatics_model in (DEFAULT_PNEUMATICS_MODEL, *others):
            bench_step(scene, pneumatics_model)
    bench_lockstep()
    bench_realtime()


if __name__ == "__main__":
    with recorded("bench_sim"):
        main()
