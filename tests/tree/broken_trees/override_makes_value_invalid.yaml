# expect: 14:41: harvest/Attempt/approach/Track: parameter 'T_max' = -1 is below the minimum 0 (from '$T_max')
params:
  T_max: 5
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Subtree: {tree: approach, params: {T_max: -1}}
  approach:
    root:
      TrackTarget: {name: Track, T_max: $T_max}
