# Recovery variant: a failed approach retracts and tries the same target once more before the
# attempt is dropped and the scheduler replans.
include: [params.yaml]
trees:
  harvest_retry:
    description: "Algorithm 1 retrying the same target once before rescheduling"
    root:
      Subtree: {tree: harvest, name: Harvest, params: {approach_tree: approach_retry}}

  approach_retry:
    description: "The policy phase, retried once on the same target after a retract and rescan"
    root:
      Sequence:
        name: ApproachAndDeliver
        memory: true
        children:
          - Recovery:
              name: RetrySameTarget
              number_of_retries: 1
              children:
                - Subtree: {tree: cycles, name: Cycles}
                - Sequence:
                    name: RetractAndReacquire
                    memory: true
                    children:
                      - Retract: {distance: $retract_distance}
                      - Subtree: {tree: perceive}
                      - Reacquire: {alpha: $alpha, tau_p: $reacquire_radius}
          - Subtree: {tree: deliver, name: Deliver}
