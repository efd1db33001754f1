# expect: 11:48: harvest/Attempt/approach: tree 'approach' has no parameter 'T_mx' to override (did you mean 'T_max'?)
params:
  T_max: 5
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Subtree: {tree: approach, params: {T_mx: 0}}
  approach:
    root:
      TrackTarget: {T_max: $T_max}
