# expect: 9:29: harvest/Sequence/aproach: unknown tree 'aproach' (did you mean 'approach'?)
trees:
  harvest:
    root:
      Sequence:
        memory: true
        children:
          - Detect
          - Subtree: {tree: aproach}
  approach:
    root: TrackTarget
