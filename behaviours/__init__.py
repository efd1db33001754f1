"""Built-in leaves of harvest-bt (installed as ``harvest_bt.behaviours``); importing registers them."""

from . import episode, grasp, motion, perception, policy, scheduling, tracking  # noqa: F401
