"""The tasks: one module per task (scene, cost, success rule, figures) behind a registry."""

from adroit_learner_node.tasks.registry import TASKS, make_task, task_config
from adroit_learner_node.tasks.spec import TaskSpec

__all__ = ["TASKS", "TaskSpec", "make_task", "task_config"]
