# expect: 7:19: harvest/Parallel: selected child 'Detcet' is not a child of this Parallel (did you mean 'Detect'?)
trees:
  harvest:
    root:
      Parallel:
        policy: success_on_selected
        selected: [Detcet]
        children: [Detect, TrackTarget]
