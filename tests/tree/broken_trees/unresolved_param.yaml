# expect: 11:47: harvest/Attempt/Track: unresolved reference '$T_mx' (did you mean '$T_max'?)
params:
  T_max: 5
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - TrackTarget: {name: Track, T_max: $T_mx}
