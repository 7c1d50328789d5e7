"""qbot_lab: a MuJoCo testbed of the QBot 2e platoon fault-classification experiment."""

__version__ = "0.1.0"

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported: offscreen EGL (software rendering on a machine
# without a GPU) unless the user chose another. Every qbot_lab module that imports mujoco comes after this.
_os.environ.setdefault("MUJOCO_GL", "egl")
