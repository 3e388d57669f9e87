"""The runtime: `rollout`, the one loop that steps a robot, and the hooks that watch it."""

from visavoid.runtime.hooks import Labeller, Progress, StepLog
from visavoid.runtime.rollout import rollout

__all__ = ["Labeller", "Progress", "StepLog", "rollout"]
