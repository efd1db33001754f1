# expect: 18:13: approach/Approach/Again: subtree cycle: harvest -> approach -> harvest
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect
          - Subtree: {tree: approach}
  approach:
    root:
      Selector:
        name: Approach
        memory: false
        children:
          - TrackTarget
          - Subtree: {tree: harvest, name: Again}
