# expect: 9:43: harvest/Attempt/Detect: parameter 'c_min' = nan is not a finite number
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect: {name: Detect, c_min: .nan}
          - TrackTarget
