"""Kept for the older import path: the Pioneer's spec is `visavoid.robot.specs.PioneerConfig`."""

from visavoid.robot.specs import PioneerConfig  # noqa: F401  kept for the older import path
