# expect: 5:3: tree 'harvest' is already defined in dup_trees/a.yaml:3:3
trees:
  approach:
    root: TrackTarget
  harvest:
    root: TrackTarget
