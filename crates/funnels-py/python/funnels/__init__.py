"""Robust manipulation from multimodal transition models (funnels) and recovery skills.

The package is the Rust extension `funnels.funnels` (the model, its parameters, the probe's
fit and the trainer), re-exported here unchanged, plus pure-Python submodules:

- `funnels.gym`: a Gymnasium-style arm (end-effector displacement plus gripper action) as the
  trainer's environment, ready-made specifications for Meta-World, and demonstrations cut from
  a scripted policy's path (docs/GYM.md). Import it explicitly: `import funnels.gym`.

The typed interface is `__init__.pyi` next to this file; documentation: docs/PYTHON.md.
"""

from .funnels import *  # noqa: F401,F403  (every public name of the extension)
from .funnels import __version__ as __version__  # noqa: F401
