# expect: 7:9: duplicate key 'memory' (first at 6:9)
trees:
  harvest:
    root:
      Sequence:
        memory: true
        memory: false
        children: [Detect]
