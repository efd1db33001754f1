# expect: 5:62: invalid YAML: did not find expected ',' or ']' (while parsing a flow sequence at 5:42)
trees:
  harvest:
    root:
      Sequence: {memory: true, children: [Detect, TrackTarget}
