"""Any Gymnasium environment as a scenario: ``--scenario gym:ID`` (or ``module:factory``)
with a task file.

>>> from scenarios.gym import make_task
>>> task = make_task("Pendulum-v1")           # the shipped task file (tasks/Pendulum-v1.toml)
>>> task.name, task.nx, task.nu
('gym:Pendulum-v1', 3, 1)
>>> env = task.make_env()                     # a GymTaskEnv: observation = the state
>>> x, info = env.reset(seed=0)

The toolkit knows a Gymnasium environment's spaces, not its task: the goal, the weights,
the success rule and the rest come from the task file (:mod:`scenarios.gym.taskfile`,
docs/any-system.md). It knows no heuristic pilot of it either: the task's pilot is a
:class:`~scenarios.gym.task.NoPilot` that says so, unless the task file names one; the
programs then take demonstrations (``--demos PATH``).
"""

from scenarios.gym.env import EnvConfig, GymTaskEnv, SuccessRule
from scenarios.gym.task import TASKS, ImportedPilot, NoPilot, built_in_task, make_task
from scenarios.gym.taskfile import KINDS, TaskSpec, read_task_file

__all__ = ["EnvConfig", "GymTaskEnv", "ImportedPilot", "KINDS", "NoPilot", "SuccessRule",
           "TASKS", "TaskSpec", "built_in_task", "make_task", "read_task_file"]
