# expect: 9:13: harvest/Attempt: unknown node type 'Detcet' (did you mean 'Detect'?)
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detcet
          - TrackTarget
