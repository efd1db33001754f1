"""Demonstration collection (docs/design.md §8): the scripted demonstrator (or a learner handed over
to it) on varied sim layouts, recorded into a LeRobotDataset.

- :mod:`.schema`: the dataset's features, rate and task;
- :mod:`.recorder`: one dataset frame per executed policy action of a run;
- :mod:`.collect`: the collection loop (``harvest-bt collect``), its options and tries;
- :mod:`.dataset`: the collected dataset on disk: created or resumed, checkpointed, rolled back;
- :mod:`.interrupts`: Ctrl-C and SIGTERM while collecting;
- :mod:`.handover`: recovery demonstrations (a learner drives, the demonstrator finishes);
- :mod:`.merge`: merging collections into one training set.
"""
