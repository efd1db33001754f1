# expect: 10:15: harvest/Attempt/Detect: leaf Detect takes no children
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect:
              children: [TrackTarget]
