description: "Scripted scene (numpy ray casting, no physics): four oranges, one hidden behind another, one behind a leaf; ground-truth detector and a servo policy. For tests and the framework demo."
backend: harvest_bt.drivers.mock.profile:build
params:
  k: 10                 # shorter chunks so persistence acts within the attempt budget
config:
  camera: {width: 320, height: 240, f: 215.0, hand_eye_translation: [0.0, -0.04, -0.06]}
  home: [0.30, 0.0, 0.45]
  policy: {chunk_size: 100, step: 0.01}
  confidence: 0.9
  scene:
    fruits:
      - {id: 1, centre: [0.70, 0.12, 0.50]}
      - {id: 2, centre: [0.72, -0.10, 0.42]}
      - {id: 3, centre: [0.68, 0.00, 0.60]}
      - {id: 4, centre: [0.861, 0.162, 0.5035]}   # on the camera ray through fruit 1 at home: hidden until 1 is picked
    leaves:
      - {centre: [0.64, -0.045, 0.42], size: [0.05, 0.10]}
    dropouts: {}
