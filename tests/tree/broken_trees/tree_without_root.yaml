# expect: 3:3: tree 'harvest' has no `root`
trees:
  harvest:
    description: "forgot the root"
