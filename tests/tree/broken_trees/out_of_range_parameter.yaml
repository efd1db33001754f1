# expect: 12:49: harvest/Attempt/Track: parameter 'tau_iou' = 1.5 is above the maximum 1.0 (from '$tau_iou')
params:
  tau_iou: 1.5
trees:
  harvest:
    root:
      Sequence:
        name: Attempt
        memory: true
        children:
          - Detect
          - TrackTarget: {name: Track, tau_iou: $tau_iou}
