# expect: 2:11: cannot include 'unknown_subtree.yaml': it defines trees (only params files can be included)
include: [unknown_subtree.yaml]
trees:
  other:
    root: Detect
