"""Kept for the older import path: FumeBot's spec is `visavoid.robot.specs.FumeBotConfig`,
its keys and motions are in `visavoid.robot.fumebot_keys`."""

from visavoid.robot.fumebot_keys import (  # noqa: F401  kept for `...sim.robots.fumebot.X`
    FUMEBOT_MOTIONS,
    motion_command,
)
from visavoid.robot.specs import FumeBotConfig  # noqa: F401  kept for the older import path
