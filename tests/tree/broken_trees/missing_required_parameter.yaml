# expect: 5:7: harvest/Attempt: missing required parameter 'memory'
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        children: [Detect, TrackTarget]
