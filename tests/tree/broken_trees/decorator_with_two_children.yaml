# expect: 6:9: harvest/Inverter: Inverter takes exactly 1 child, got 2
trees:
  harvest:
    root:
      Inverter:
        children: [Detect, TrackTarget]
