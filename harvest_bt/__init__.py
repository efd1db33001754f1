"""harvest-bt: a behaviour-tree task framework for robotic fruit harvesting (HarvestPoint-ACT).

The core (this package) holds tree loading and the node registry, configuration, the blackboard
schema, the method's geometry as plain numpy functions, metrics, visualisation and the CLI.
Leaves live in :mod:`harvest_bt.behaviours`, backends in :mod:`harvest_bt.drivers`.
"""

__version__ = "0.1.0"
