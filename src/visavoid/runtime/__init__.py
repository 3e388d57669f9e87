"""The runtime: `rollout`, the one loop that steps a robot (`Rollout`, its state, for a
caller that owns the loop), and the hooks that watch it."""

from visavoid.runtime.hooks import Labeller, Progress, StepLog
from visavoid.runtime.rollout import Rollout, rollout

__all__ = ["Labeller", "Progress", "Rollout", "StepLog", "rollout"]
