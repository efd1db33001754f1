# expect: 10:40: harvest/Attempt/Track: unknown parameter 'T_mx' for TrackTarget (did you mean 'T_max'?)
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect
          - TrackTarget: {name: Track, T_mx: 3}
