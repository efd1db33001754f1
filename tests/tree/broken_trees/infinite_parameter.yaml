# expect: 12:47: harvest/Attempt/Track: parameter 'alpha' = -inf is not a finite number (from '$alpha')
params:
  alpha: -.inf
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect
          - TrackTarget: {name: Track, alpha: $alpha}
