"""The controller's ``run_episode`` action (``adroit_interfaces/action/RunEpisode``): server and client.

An episode lasts seconds in realtime, so it is an action, not a service: the goal is
answered at once, feedback comes about once a second (`FEEDBACK_PERIOD_S`), the result
comes when the episode ends, and a client may cancel. A goal is always accepted; one
that cannot run (a policy version that is not the active one, an episode already
running, no policy) is aborted at once with the reason in its result's ``fault``: an
action's rejection carries no reason.

    ros2 action send_goal /adroit/run_episode adroit_interfaces/action/RunEpisode \\
        "{policy_version: -1}" --feedback

The result, as a dict (`result_summary`), is the episode's summary: ``sample_id`` (the
``samples`` message recorded, or None), ``ticks``, ``wall_s`` and ``fault`` (None on
success).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from adroit_interfaces.action import RunEpisode
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.task import Future

from adroit_msgs_py import names
from adroit_policy_node.episode import Episode, EpisodeConfig, summary
from adroit_policy_node.session import PolicySession

FEEDBACK_PERIOD_S = 1.0
"""How often a running episode's progress is published as feedback, s."""

CANCELED = "canceled by the client"
"""The `fault` of a canceled episode's result."""


def result_message(answer: dict) -> RunEpisode.Result:
    """The action result of an episode summary (`adroit_policy_node.episode.summary`)."""
    return RunEpisode.Result(success=answer["fault"] is None, sample_id=answer["sample_id"] or "",
                             ticks=int(answer["ticks"]), wall_s=float(answer["wall_s"]),
                             fault=answer["fault"] or "")


def result_summary(result: RunEpisode.Result) -> dict:
    """The summary dict of an action result (the inverse of `result_message`)."""
    return {"sample_id": result.sample_id or None, "ticks": result.ticks, "wall_s": result.wall_s,
            "fault": result.fault or None}


def _goal_id(goal_handle) -> bytes:
    return bytes(goal_handle.goal_id.uuid)


class EpisodeActionServer:
    """Serves ``run_episode`` for `session` (guarded by `lock`) on `node`.

    `config_for()` reads the node's episode parameters when a goal starts; `on_fault()` is
    called after an episode that ended with a fault.
    """

    def __init__(self, node, lock: threading.Lock, session: PolicySession,
                 config_for: Callable[[], EpisodeConfig], on_fault: Callable[[], None]):
        self._lock, self._session = lock, session
        self._config_for, self._on_fault = config_for, on_fault
        self._running: dict[bytes, tuple[object, Episode]] = {}  # goal id -> (handle, episode) while it runs
        self._server = ActionServer(
            node, RunEpisode, names.RUN_EPISODE, execute_callback=self._execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT, cancel_callback=self._cancel,
            callback_group=ReentrantCallbackGroup())
        node.create_steady_timer(FEEDBACK_PERIOD_S, self._feedback, callback_group=MutuallyExclusiveCallbackGroup())

    async def _execute(self, goal_handle) -> RunEpisode.Result:
        done = Future()
        with self._lock:
            config = self._config_for()
            refusal = self._session.refusal(config.ticks, int(goal_handle.request.policy_version))
            episode = None if refusal else self._session.begin(config, done.set_result)
            if episode is not None:
                self._running[_goal_id(goal_handle)] = (goal_handle, episode)
        if episode is None:
            goal_handle.abort()
            return result_message(summary(None, refusal, 0, 0.0))
        await done  # completed by the frame, tick, watchdog or cancel that ends the episode
        with self._lock:
            self._running.pop(_goal_id(goal_handle), None)
        answer = episode.summary(time.monotonic())
        if answer["fault"] is None:
            goal_handle.succeed()
        elif goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
            self._on_fault()
        return result_message(answer)

    def _cancel(self, goal_handle) -> CancelResponse:
        with self._lock:
            running = self._running.get(_goal_id(goal_handle))
            ended = running is not None and self._session.cancel(running[1], CANCELED)
        return CancelResponse.ACCEPT if ended else CancelResponse.REJECT

    def _feedback(self) -> None:
        with self._lock:
            running = [(handle, episode.ticks, episode.config.ticks) for handle, episode in self._running.values()]
        for handle, tick, ticks in running:
            handle.publish_feedback(RunEpisode.Feedback(tick=tick, ticks=ticks))

class EpisodeGoal:
    """One ``run_episode`` goal sent with `client` (an ActionClient of `episode_client`); poll it
    from any thread while the node spins in another. `feedback` collects (tick, ticks)."""

    def __init__(self, client: ActionClient, policy_version: int = -1):
        self.feedback: list[tuple[int, int]] = []
        self._handle = None
        self._result: dict | None = None
        self._done = threading.Event()
        sent = client.send_goal_async(RunEpisode.Goal(policy_version=int(policy_version)),
                                      feedback_callback=self._on_feedback)
        sent.add_done_callback(self._on_sent)

    def _on_feedback(self, message) -> None:
        self.feedback.append((message.feedback.tick, message.feedback.ticks))

    def _on_sent(self, future) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            self._finish(summary(None, "goal rejected", 0, 0.0))
            return
        self._handle = handle
        handle.get_result_async().add_done_callback(lambda f: self._finish(result_summary(f.result().result)))

    def _finish(self, answer: dict) -> None:
        self._result = answer
        self._done.set()

    def done(self) -> bool:
        return self._done.is_set()

    def result(self) -> tuple[bool, dict]:
        """(success, summary) once `done`."""
        if self._result is None:
            raise RuntimeError("the episode has not ended")
        return self._result["fault"] is None, self._result

    def cancel(self) -> None:
        """Ask the controller to end the episode now (its result then says it was canceled)."""
        if self._handle is not None and not self.done():
            self._handle.cancel_goal_async()


def episode_client(node, action: str = names.RUN_EPISODE) -> ActionClient:
    """An action client of the controller's ``run_episode`` (relative `action`: the node's namespace)."""
    return ActionClient(node, RunEpisode, action, callback_group=ReentrantCallbackGroup())
