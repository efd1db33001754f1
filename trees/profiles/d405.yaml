description: "Look only: a RealSense D405 (live, or a recording: config camera.bag) and the learned detector, no arm; run the look tree (harvest-bt run look --profile d405) for an overlay per frame"
backend: harvest_bt.drivers.look_profile:build
params: {}
config:
  camera: {width: 640, height: 480, fps: 30}   # also serial: "…", bag: FILE (.db3/.bag), realtime_playback: true
  detector: {type: learned, checkpoint: "shipped:hp-detector"}
  mount: null               # the camera in the base frame, {position: [x, y, z], rpy: [r, p, y]}; null: the camera frame
