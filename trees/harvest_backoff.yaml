# Recovery variant: when the target stays lost, back off along the approach axis, rescan and try to
# find it again before aborting the attempt.
include: [params.yaml]
trees:
  harvest_backoff:
    description: "Algorithm 1 with back-off-and-rescan before abort"
    root:
      Subtree: {tree: harvest, name: Harvest, params: {policy_loop_tree: policy_loop_backoff}}

  policy_loop_backoff:
    description: "The policy loop; on a lost target, back off, rescan and reacquire once"
    root:
      Recovery:
        name: LoopWithRescan
        number_of_retries: 1
        children:
          - Subtree: {tree: policy_loop}
          - Sequence:
              name: BackOffAndRescan
              memory: true
              children:
                - BackOff: {distance: $backoff_distance}
                - Subtree: {tree: perceive}
                - Reacquire: {alpha: $alpha, tau_p: $reacquire_radius}
