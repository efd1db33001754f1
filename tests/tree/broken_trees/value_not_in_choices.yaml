# expect: 6:17: harvest/Parallel: parameter 'policy' = 'success_on_any' is not one of 'success_on_all', 'success_on_one', 'success_on_selected' (did you mean 'success_on_one'?)
trees:
  harvest:
    root:
      Parallel:
        policy: success_on_any
        children: [Detect, TrackTarget]
