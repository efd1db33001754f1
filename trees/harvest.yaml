# Algorithm 1 of HarvestPoint-ACT as a behaviour tree, built from named subtrees.
# The recovery variants (harvest_*.yaml) reuse this tree and swap one subtree through the
# *_tree parameters below: a different strategy is a tree edit, never a code edit.
include: [params.yaml]
params:
  select_tree: select              # how the target of an attempt is chosen
  approach_tree: approach          # the policy phase of an attempt, then delivery
  policy_loop_tree: policy_loop    # the cycles of Algorithm 1's inner loop

trees:
  harvest:
    description: "Algorithm 1: detect, schedule by eq. (8), approach with the ACT policy while holding the target through misses (abort after T_max), deliver; replan after every attempt"
    root:
      Selector:
        name: Harvest
        memory: true
        children:
          - Repeat:
              name: WhileFruitsRemain
              num_success: -1
              child:
                Sequence:
                  name: Attempt
                  memory: true
                  children:
                    - EpisodeBudget: {max_attempts: $max_attempts, max_duration: $max_duration}
                    - MoveHome
                    - Subtree: {tree: $select_tree, name: SelectTarget}
                    - Selector:
                        name: GraspOrRecover
                        memory: true
                        children:
                          - Subtree: {tree: $approach_tree, name: Approach}
                          - Subtree: {tree: recover, name: Recover}
          - EndEpisode

  perceive:
    description: "Detect (eq. 4; a lost frame is captured again, up to lost_frames in a row) and build the candidate set (eq. 5-7)"
    root:
      Sequence:
        name: Perceive
        memory: true
        children:
          - Retry:
              name: Capture
              num_failures: $lost_frames
              child: Detect
          - BuildCandidates: {c_min: $c_min, tau_z: $tau_z, window: $W, lambda_d: $lambda_d,
                              lambda_z: $lambda_z, delta: $delta, r: $r}

  select:
    description: "Redetect and rerank from scratch (Section III-C); FAILURE when no candidate is left"
    root:
      Sequence:
        name: Select
        memory: true
        children:
          - Subtree: {tree: perceive}
          - Schedule: {w_o: $w_o, w_d: $w_d, standoff: $standoff, workspace_diameter: $workspace_diameter,
                       max_failures: $max_failures}

  approach:
    description: "The policy phase within the attempt budget, then retract, carry to the bin and release"
    root:
      Sequence:
        name: ApproachAndDeliver
        memory: true
        children:
          - Subtree: {tree: cycles, name: Cycles}
          - Subtree: {tree: deliver, name: Deliver}

  cycles:
    description: "Algorithm 1's inner loop under the attempt budget (run clock)"
    root:
      Timeout:
        name: AttemptBudget
        duration: $attempt_budget
        child:
          Subtree: {tree: $policy_loop_tree, name: PolicyLoop}

  policy_loop:
    description: "Repeat detect, track (steps 1-3), query, execute k actions until the grasp is completed"
    root:
      Selector:
        name: UntilGrasped
        memory: false
        children:
          - GraspCompleted
          - SuccessIsRunning:
              name: NextCycle
              child:
                Sequence:
                  name: Cycle
                  memory: true
                  children:
                    - Subtree: {tree: perceive}
                    - TrackTarget: {alpha: $alpha, gamma: $gamma, tau_iou: $tau_iou, tau_p: $tau_p, T_max: $T_max}
                    - QueryPolicy: {min_actions: $k}
                    - ExecuteChunk: {k: $k}

  deliver:
    description: "Pull the fruit off, carry it to the bin, release, record the success"
    root:
      Sequence:
        name: Deliver
        memory: true
        children:
          - Retract: {distance: $retract_distance}
          - MoveToBin
          - Release
          - RecordAttempt: {outcome: success}

  recover:
    description: "Step 3: record the dropped attempt, retract and open the gripper; the next attempt reschedules from scratch"
    root:
      Sequence:
        name: RecordAndRetract
        memory: true
        children:
          - RecordAttempt: {outcome: failure}
          - Retract: {distance: $retract_distance}
          - Release
