"""Kept for the older import path: the aerial robot's spec is
`visavoid.robot.specs.AerialConfig`."""

from visavoid.robot.specs import AerialConfig  # noqa: F401  kept for the older import path
