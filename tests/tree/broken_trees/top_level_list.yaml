# expect: 2:1: the top level must be a mapping with `trees` and/or `params`, got list
- harvest:
    root: Detect
