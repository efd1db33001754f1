# expect: 7:9: harvest/Recovery: Recovery takes exactly 2 children, got 3
trees:
  harvest:
    root:
      Recovery:
        number_of_retries: 2
        children: [TrackTarget, Execute, Detect]
