# Look only (a camera and no arm: the d405 profile). Every frame: detect (eq. 4), build the candidates
# (eq. 5-7) and rank them (eq. 8); the run writes one overlay per frame (masks, harvest points, φ, J,
# the target the scheduler would choose). Nothing moves.
include: [params.yaml]
params:
  max_frames: 1000       # frames to look at (a recording may end sooner; lost_frames lost in a row end it too)

trees:
  look:
    description: "Look only, no arm: detect, build candidates and rank them by eq. (8) on every frame, with an overlay per frame; ends after max_frames or lost_frames lost in a row"
    root:
      Sequence:
        name: Look
        memory: true
        children:
          - FailureIsSuccess:
              child:
                Repeat:
                  name: EveryFrame
                  num_success: $max_frames
                  child:
                    Sequence:
                      name: LookOnce
                      memory: true
                      children:
                        - Subtree: {tree: perceive}   # its Capture retries a lost frame, lost_frames in a row
                        - Rank: {w_o: $w_o, w_d: $w_d, standoff: $standoff, workspace_diameter: $workspace_diameter}
          - EndEpisode
