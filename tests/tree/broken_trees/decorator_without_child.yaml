# expect: 8:13: harvest/Sequence/NotDetected: Inverter needs a `child`
trees:
  harvest:
    root:
      Sequence:
        memory: true
        children:
          - Inverter: {name: NotDetected}
