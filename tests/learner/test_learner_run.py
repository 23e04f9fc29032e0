"""The learning run: outputs, resume, refusal of a used directory, and the ROS / in-process parity."""

import json

import numpy as np
import pytest
from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.learn import sim_node_parameters
from adroit_learner_node.run import LearningRun, RunSettings, close_valves
from adroit_learner_node.sample_source import EpisodeRequest, RosSampleSource
from adroit_learner_node.tasks import make_task
from adroit_learner_node.tasks.positioning import positioning
from adroit_learner_node.tasks.rotation import ROTATION_ANGLE_RAD, hand_axes, rotation
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_policy_node.policy_files import load_policy
from rosgraph import wait_for

from adroit_msgs_py import geometry, names


@pytest.fixture(scope="module")
def short_task():
    return positioning("assisted", horizon=8)


def test_a_run_writes_its_outputs_and_resumes_where_it_stopped(tmp_path, short_task):
    source = InProcessSampleSource(short_task.sim, short_task.layout)
    settings = RunSettings(iterations=2, samples=3, seed=1, out_dir=tmp_path)
    rows = LearningRun(short_task, source, settings, LearnerConfig()).run()
    assert [r["iteration"] for r in rows] == [0, 1]
    for key in ("cost_mean", "cost_std", "cost_joint", "cost_action", "kl", "eta", "step_mult", "wall_s",
                "final_joint_error_rad"):
        assert np.isfinite(rows[-1][key]), key
    for name in ("metrics.jsonl", "checkpoint.npz", "learning_curve.png", "policy.npz", "run.json"):
        assert (tmp_path / name).is_file(), name
    # policy.npz is the returned iterate: a controller that collected samples (versions 0 and 1),
    # never the final update (version 2), which only the checkpoint keeps.
    returned = rows[-1]["returned_iteration"]
    assert returned in (0, 1) and rows[-1]["returned_why"]
    assert load_policy(tmp_path / "policy.npz").version == returned

    with pytest.raises(FileExistsError, match="--resume"):
        LearningRun(short_task, source, settings, LearnerConfig())

    # A row appended to the metrics past the checkpoint (a kill mid-write) is
    # dropped on resume, and that iteration is redone.
    with open(tmp_path / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"iteration": 2, "cost_mean": 0.0}) + "\n")
    resumed = LearningRun(short_task, source, RunSettings(3, 3, 1, tmp_path, resume=True), LearnerConfig())
    assert resumed.learner.iteration == 2 and len(resumed.rows) == 2
    rows = resumed.run()
    assert [r["iteration"] for r in rows] == [0, 1, 2]
    assert rows[2]["cost_mean"] != 0.0
    # The resumed run returns the iterate the rows name, from the checkpoint if it is an old one.
    assert load_policy(tmp_path / "policy.npz").version == rows[2]["returned_iteration"]
    source.close()


def row(cost_mean, cost_std=0.0, n=5, noise=0.0):
    return {"cost_mean": cost_mean, "cost_std": cost_std, "n_samples": n, "initial_state_noise": noise}


@pytest.mark.parametrize("costs, stds, noises, expected", [
    ([10.0], [1.0], None, 0),
    ([10, 8, 9, 12], [0.0] * 4, None, 1),                  # the lowest mean
    ([10, 8, 8, 12], [0.0] * 4, None, 2),                  # a tie goes to the later
    ([10, 8, 8.5, 12, 11], [5.0] * 5, None, 2),            # the latest within one s.e. (5/sqrt 5) of the best
    ([10, 8, 8.5, 12, 11], [1.0] * 5, None, 1),            # the same costs, less noise: the best itself
    ([100, 1, 2, 50, 40, 45], [0.0] * 6, [0, 0, 0, 0.1, 0.1, 0.1], 4),  # only iterates sampled as the last
])
def test_the_returned_iterate_is_the_latest_the_samples_cannot_tell_from_the_best(costs, stds, noises, expected):
    from adroit_learner_node.run import returned_iterate

    rows = [row(c, s, noise=(noises[i] if noises else 0.0)) for i, (c, s) in enumerate(zip(costs, stds))]
    returned, why = returned_iterate(rows)
    assert returned == expected, why
    # Never worse than the best comparable iterate by more than its standard error.
    same = [r for r in rows if r["initial_state_noise"] == rows[-1]["initial_state_noise"]]
    best = min(same, key=lambda r: r["cost_mean"])
    assert rows[returned]["cost_mean"] <= best["cost_mean"] + best["cost_std"] / np.sqrt(5)
    # Followed iteration by iteration, the choice only stays or moves to the newest iterate, so a
    # run needs to keep one policy besides its learner's.
    for n in range(2, len(rows) + 1):
        assert returned_iterate(rows[:n])[0] in (returned_iterate(rows[:n - 1])[0], n - 1)
    with pytest.raises(ValueError, match="no iterations"):
        returned_iterate([])


def test_a_heading_spread_starts_each_episode_at_its_own_heading_around_the_tasks(tmp_path):
    import math
    from dataclasses import replace


    scratch = make_task("pickup", "scratch", horizon=2)
    task = replace(scratch, sim=replace(scratch.sim, heading_rad=math.radians(30.0)))
    source = InProcessSampleSource(task.sim, task.layout)
    spread = LearningRun(task, source, RunSettings(1, 6, 3, tmp_path / "a", heading_spread_deg=9.0), LearnerConfig())
    yaws = [r.heading_rad for r in spread.requests(0)]
    assert all(math.radians(21.0) <= y <= math.radians(39.0) for y in yaws)
    assert len(set(yaws)) == 6 and yaws != [r.heading_rad for r in spread.requests(1)]
    again = LearningRun(task, source, RunSettings(1, 6, 3, tmp_path / "b", heading_spread_deg=9.0), LearnerConfig())
    assert [r.heading_rad for r in again.requests(0)] == yaws
    assert json.loads((tmp_path / "a" / "run.json").read_text())["heading_spread_deg"] == 9.0
    # The heading reaches the physics: each sample's tube starts where its request said (within the
    # mocap noise, 0.15 deg measured; the spread is 18 deg wide).
    rot = task.layout.slice("obj_rot")
    requests = spread.requests(0)[:2]
    for request, sample in zip(requests, source.collect(spread.policy(), requests)):
        assert geometry.heading_of_rotvec(sample.states[0, rot]) == pytest.approx(request.heading_rad, abs=0.01)  # mocap noise
    plain = LearningRun(task, source, RunSettings(1, 2, 3, tmp_path / "c"), LearnerConfig())
    assert [r.heading_rad for r in plain.requests(0)] == [None, None]
    source.close()
    with pytest.raises(ValueError, match="heading_spread_deg"):
        RunSettings(1, 1, 0, tmp_path, heading_spread_deg=float("nan"))


def test_tasks_and_variants_are_named_as_documented():
    for variant in ("assisted", "against"):
        for target in ("curl", "point"):
            task = make_task("positioning", variant, target=target)
            assert task.sim.gravity == variant and task.layout.dim == 88
    for variant in ("cw", "ccw", "cw-ccw", "cw-no-wrist", "horizontal-cw", "horizontal-ccw"):
        task = rotation(variant)
        assert task.layout.dim == 100 and task.horizon == 100
    with pytest.raises(ValueError, match="unknown variant 'sideways'"):
        make_task("rotation", "sideways")
    with pytest.raises(ValueError, match="unknown task"):
        make_task("juggling")


def test_rotation_figures_count_success_drops_and_angle():
    task = rotation("ccw", horizon=4)
    lay = task.layout
    states = np.zeros((3, 5, lay.dim))
    states[:, :, lay.slice("obj_pos")] = [0.0, 0.0, 0.5]
    vertical = hand_axes()[0]  # the palm's normal: the turn's axis
    target = ROTATION_ANGLE_RAD * vertical
    states[0, -1, lay.slice("obj_rot")] = target                                            # on target
    states[1, -1, lay.slice("obj_rot")] = (ROTATION_ANGLE_RAD - np.radians(30)) * vertical  # 30 deg short
    states[2, -1, lay.slice("obj_rot")] = target
    states[2, -1, lay.slice("obj_pos")] = [0.0, 0.0, 0.3]              # on target but dropped
    fig = task.figures(states)
    assert fig["success_rate"] == pytest.approx(1 / 3)
    assert fig["dropped"] == 1
    assert fig["final_object_angle_error_deg"] == pytest.approx(10.0)


def test_closed_valves_hold_the_wrist():
    T, du, dx = 3, 40, 100
    rng = np.random.default_rng(0)
    policy = LinearGaussianPolicy(K=rng.normal(size=(T, du, dx)), k=rng.normal(size=(T, du)),
                                  chol=np.tile(np.eye(du), (T, 1, 1)), dt=0.05)
    held = close_valves(policy, rotation("cw-no-wrist").closed_valves)
    wrist = slice(0, 4)
    assert np.all(held.K[:, wrist] == 0) and np.all(held.k[:, wrist] == 0)
    assert np.all(held.chol[:, wrist] == 0) and np.all(held.chol[:, 4:, 4:] == policy.chol[:, 4:, 4:])


@pytest.mark.graph
@pytest.mark.parametrize("task_name", ["positioning", "rotation"])
def test_ros_and_in_process_sources_give_identical_samples(launch, ros_node, short_task, task_name):
    """Parity: the same policy and seeds through the lockstep graph and in process, without and
    with an object (whose pose reaches the controller through motion capture)."""
    if task_name == "rotation":
        short_task = rotation("cw-no-wrist", horizon=8)
    ns = names.DEFAULT_NAMESPACE
    launch("adroit_sim_node", "sim", params=sim_node_parameters(short_task.sim))
    launch("adroit_policy_node", "policy", params={names.PARAM_TIMING: names.TIMING_LOCKSTEP,
                                                   names.PARAM_STATE_LAYOUT: short_task.layout.name})
    rng = np.random.default_rng(3)
    T, du, dx = short_task.horizon, 40, short_task.layout.dim
    policy = LinearGaussianPolicy(K=0.01 * rng.normal(size=(T, du, dx)), k=0.3 * rng.normal(size=(T, du)),
                                  chol=np.tile(0.3 * np.eye(du), (T, 1, 1)), dt=0.05, version=7)
    requests = [EpisodeRequest(noise_seed=11, init_seed=5, init_noise_fraction=0.05),
                EpisodeRequest(noise_seed=12, init_seed=6, init_noise_fraction=0.0)]
    ros = RosSampleSource(ros_node.node, [ns], timeout_s=60)
    ros.wait_ready()
    via_ros = ros.collect(policy, requests)
    local = InProcessSampleSource(short_task.sim, short_task.layout)
    in_process = local.collect(policy, requests)
    for a, b in zip(via_ros, in_process):
        assert not isinstance(a, Exception), a
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.observations["tactile"], b.observations["tactile"])
    assert not np.array_equal(via_ros[0].states, via_ros[1].states)
    ros.close()
    local.close()


def test_a_placement_gate_releases_every_waiting_worker_once_and_close_stops_them():
    import threading

    from adroit_learner_node.sample_source import EpisodeError, PlacementGate

    seen = []
    gate = PlacementGate(on_change=seen.append)
    assert gate.confirm() == []  # nobody waits: nothing to release
    results = []

    def worker(ns):
        try:
            gate.wait(ns)
            results.append(ns)
        except EpisodeError as exc:
            results.append(str(exc))

    threads = [threading.Thread(target=worker, args=(ns,)) for ns in ("/a", "/b")]
    threads[0].start()
    assert wait_for(lambda: gate.waiting == ["/a"], 5)
    threads[1].start()
    assert wait_for(lambda: gate.waiting == ["/a", "/b"], 5)
    assert gate.confirm() == ["/a", "/b"]
    for t in threads:
        t.join(5)
    assert sorted(results) == ["/a", "/b"] and seen == [["/a"], ["/a", "/b"], []]
    late = threading.Thread(target=worker, args=("/c",))
    late.start()
    assert wait_for(lambda: gate.waiting == ["/c"], 5)
    gate.close()
    late.join(5)
    assert results[-1] == "/c: stopped while waiting for the object to be placed"


@pytest.mark.graph
def test_after_a_homing_reset_the_learner_waits_for_the_person_and_goes_on_when_called(domain_id, ros_node):
    """The learner node's ~/confirm_reset and placement status, with a test double of the sim's reset."""
    import threading

    import rclpy
    from adroit_learner_node.learner_node import LearnerNode
    from adroit_learner_node.sample_source import RosWorker
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import MultiThreadedExecutor
    from std_srvs.srv import Trigger

    from adroit_msgs_py import qos

    method = {"value": "homing"}

    def on_reset(request, response):
        response.success = True
        response.message = json.dumps({"stamp_ns": 1, "method": method["value"], "settled": True,
                                       "max_joint_error_rad": 0.01})
        return response

    ros_node.node.create_service(Trigger, names.RESET, on_reset)
    diagnostics = ros_node.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    learner = LearnerNode(context=context, namespace=names.DEFAULT_NAMESPACE)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    executor.add_node(learner)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        worker = RosWorker(learner, names.DEFAULT_NAMESPACE, timeout_s=20, placement=learner.placement)
        assert worker._reset.wait_for_service(timeout_sec=20)
        answers = []
        waiting = threading.Thread(target=lambda: answers.append(worker.reset()))
        waiting.start()
        service = "/adroit/learner/confirm_reset"

        def placement(level):
            return [s for a in diagnostics for s in a.status if s.name == "learner: placement" and s.level == level]

        assert wait_for(lambda: placement(DiagnosticStatus.WARN), 10)
        status = placement(DiagnosticStatus.WARN)[-1]
        assert "place the object" in status.message and service in status.message
        assert waiting.is_alive() and answers == []
        confirmed = ros_node.call(Trigger, service)
        assert confirmed.success and "/adroit" in confirmed.message
        waiting.join(10)
        assert answers[0]["method"] == "homing"
        assert wait_for(lambda: placement(DiagnosticStatus.OK), 10)
        assert not ros_node.call(Trigger, service).success  # nothing waits now
        method["value"] = "driver"  # a hand that resets itself: no wait
        assert worker.reset()["method"] == "driver"
        method["value"] = "homing"  # a task without an object: no gate, no wait
        assert RosWorker(learner, names.DEFAULT_NAMESPACE, timeout_s=20).reset()["method"] == "homing"
    finally:
        learner.placement.close()
        executor.shutdown()
        learner.destroy_node()
        rclpy.try_shutdown(context=context)
