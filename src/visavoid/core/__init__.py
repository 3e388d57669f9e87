"""Shared vocabulary of the rollout: the step record and the hook and task protocols.

Nothing here imports MuJoCo, torch or the simulator: a robot agent, a remote client or a
test can use these types without them.
"""

from visavoid.core.step import Decision, Hook, Step, Task

__all__ = ["Decision", "Hook", "Step", "Task"]
