"""visavoid: learned obstacle avoidance from camera images.

Importing the package is cheap: MuJoCo, PyTorch, OpenCV and h5py load in the modules that
use them.

>>> import visavoid
>>> visavoid.__version__
'0.1.0'
"""

import os as _os

__version__ = "0.1.0"

# MuJoCo reads MUJOCO_GL when it is first imported: choose headless EGL early, so that a
# script importing visavoid and then mujoco renders without a display.
_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("LP_NUM_THREADS", "0")  # llvmpipe threads cost more than they give

__all__ = ["__version__"]
