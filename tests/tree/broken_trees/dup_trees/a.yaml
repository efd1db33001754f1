# The first definition of `harvest`; b.yaml defines it again.
trees:
  harvest:
    root: Detect
