# expect: 2:1: unknown top-level key 'tress' (did you mean 'trees'?)
tress:
  harvest:
    root: Detect
