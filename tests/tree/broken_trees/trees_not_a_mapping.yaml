# expect: 3:3: `trees` must be a mapping of tree name -> tree, got list ['harvest']
trees:
  - harvest
