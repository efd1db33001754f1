"""Learning, on top of the core and the drivers (docs/design.md §8, §9): it may import anything below it.

- :mod:`.collection`: demonstration collection into a LeRobotDataset (the dataset schema, the
  recorder, recovery demonstrations, merging);
- :mod:`.training`: training through LeRobot and the compact export;
- :mod:`.evaluation`: the paper's evaluation protocol (Tables I and II) and the per-query log.

The run-time that loads and queries a trained checkpoint is :mod:`harvest_bt.policy`, part of the core.
"""
