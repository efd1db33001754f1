# expect: 8:13: harvest/Sequence: a node must be a type name or a single-key mapping {Type: settings}, got a mapping with keys 'TrackTarget', 'T_max' (are the settings indented under 'TrackTarget'?)
trees:
  harvest:
    root:
      Sequence:
        memory: true
        children:
          - TrackTarget:
            T_max: 3
