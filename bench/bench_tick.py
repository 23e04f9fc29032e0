"""Where a lockstep tick's time goes: each part of the path timed alone, beside the whole graph.

A lockstep tick of the rotation scene (dx = 100, du = 40) is, in order:

1. physics: the driver's 25 steps of 2 ms (`MujocoDriver.step`);
2. read: the driver's reading at the new state (`mj_forward`, sensor noise, markers);
3. sim encode: the frame's seven messages built from the reading (`frame_publisher.frame_messages`);
4. sim serialize: rclpy's CDR serialization of those messages (what `publish` does first);
5. controller deserialize and decode: back to messages, then to arrays (`STREAM_DECODERS`) and
   the state x (`FrameAssembler`);
6. policy: the linear-Gaussian controller's action with noise (`EpisodeRunner.act`);
7. command encode and serialize, then the sim's deserialize and decode (`valves_from_msg`).

Each part runs alone in this process, `--ticks` times, and prints its median. Then a real sim
node and controller node (two processes, Fast DDS) run `--episodes` lockstep episodes, and the
whole tick is printed beside the sum of the parts: the rest is DDS transport, the executors'
wake-ups and the nodes' own bookkeeping. The figure to bring below 1 is the ratio of everything
but physics to physics, both measured in the graph's own ticks: the sim node counts the time
its driver spends stepping (`physics_s` on its /diagnostics), so the machine's speed, which
drifts between one measurement and the next on shared cores, cancels out. Figures only;
nothing is asserted.

Run: source env.sh && python bench/bench_tick.py [--ticks 2000] [--episodes 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "policy")]

from results import recorded  # noqa: E402


def median_ms(fn, n: int, before=lambda: None) -> float:
    """Median wall time of `fn()` over `n` calls, ms (after 20 warm-up calls), each call after an
    untimed `before()`."""
    times = []
    for i in range(20 + n):
        before()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times[20:])


def parts(n: int) -> dict[str, float]:
    """Median ms of each part of the tick, alone in this process."""
    from policy_factories import random_lg
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    from adroit_msgs_py import sensors
    from adroit_msgs_py.layout import HAND_OBJECT
    from adroit_msgs_py.timing import STEPS_PER_PERIOD
    from adroit_policy_node.episode import EpisodeConfig, EpisodeRunner
    from adroit_policy_node.factory import build_controller
    from adroit_policy_node.frames import FrameAssembler
    from adroit_policy_node.policy_node import STREAM_DECODERS
    from adroit_sim_node.frame_publisher import frame_messages
    from adroit_sim_node.settings import SimSettings, open_driver

    driver = open_driver(SimSettings(driver="mujoco", scene="rotation"))
    u = np.zeros(40)
    out = {}

    def physics():
        driver.write(u)
        driver.step(STEPS_PER_PERIOD)

    out["1. physics (25 steps)"] = median_ms(physics, n)
    out["2. driver read"] = median_ms(driver.read, n, before=physics)  # each read at a new state
    reading = driver.read()
    out["3. sim encode (7 messages)"] = median_ms(lambda: frame_messages(reading, 1), n)
    msgs = frame_messages(reading, 1)
    types = {topic: type(m) for topic, m in msgs.items()}
    out["4. sim serialize"] = median_ms(lambda: [serialize_message(m) for m in msgs.values()], n)
    wire = {topic: serialize_message(m) for topic, m in msgs.items()}
    streams = {topic: w for topic, w in wire.items() if topic in STREAM_DECODERS}
    assembler = FrameAssembler(HAND_OBJECT)
    frames = []
    tick = [0]

    def controller_in():
        tick[0] += 1
        frame = None
        for topic, w in streams.items():
            msg = deserialize_message(w, types[topic])
            msg.header.stamp.nanosec = tick[0]  # a new frame each time, as the sim's stamps are
            stamp, values = STREAM_DECODERS[topic][1](msg)
            frame = assembler.add(topic, stamp, values, 0.0) or frame
        frames.append(frame)

    out["5. controller deserialize + decode"] = median_ms(controller_in, n)
    frame = next(f for f in frames if f is not None)
    policy = random_lg(np.random.default_rng(2), n + 40, HAND_OBJECT.dim)
    runner = EpisodeRunner(build_controller(policy, HAND_OBJECT), EpisodeConfig(ticks=n + 40, noise_seed=1), "b")
    out["6. policy (linear-Gaussian, noise)"] = median_ms(lambda: runner.act(frame), n)
    command = np.random.default_rng(3).uniform(-1, 1, 40)

    def command_path():
        w = serialize_message(sensors.valves_to_msg(command))
        sensors.valves_from_msg(deserialize_message(w, Float64MultiArray))

    out["7. command encode + serialize + sim decode"] = median_ms(command_path, n)
    driver.deactivate()
    return out


def graph_tick(ticks: int, episodes: int) -> tuple[float, float]:
    """Mean ms per tick of lockstep episodes through a real sim and controller node, and the mean
    ms of those ticks that the sim's driver spent stepping."""
    from bench_policy import lockstep_graph_episodes

    walls, _, sim = lockstep_graph_episodes(ticks, episodes)
    n = ticks * len(walls)
    return 1e3 * sum(walls) / n, 1e3 * float(sim["physics_s"]) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000, help="calls per part")
    parser.add_argument("--episodes", type=int, default=5, help="lockstep episodes of 100 ticks through the graph")
    args = parser.parse_args()
    timed = parts(args.ticks)
    whole, physics = graph_tick(100, args.episodes)
    print(f"lockstep tick of the rotation scene (dx=100, du=40): median ms per tick, {args.ticks} calls per part")
    for name, ms in timed.items():
        print(f"  {name:<46} {ms:7.3f} ms  {100 * ms / whole:5.1f} %")
    rest = whole - sum(timed.values())
    print(f"  {'8. the rest: DDS, executors, node bookkeeping':<46} {rest:7.3f} ms  {100 * rest / whole:5.1f} %")
    print(f"  {'whole tick through the graph (2 processes)':<46} {whole:7.3f} ms  100.0 %")
    print(f"  {'of which the sim node stepping its driver':<46} {physics:7.3f} ms  {100 * physics / whole:5.1f} %")
    print(f"ROS overhead per frame / physics per frame: {(whole - physics) / physics:.2f} "
          f"(the graph's ticks less their physics, over their physics; target < 1)")


if __name__ == "__main__":
    with recorded("bench_tick"):
        main()
