# expect: 12:22: harvest/Attempt/Track: parameter 'T_max' expects int, got str 'five'
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect
          - TrackTarget:
              name: Track
              T_max: five
