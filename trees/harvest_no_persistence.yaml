# Ablation: no target persistence. The attempt is aborted at the first detection miss.
include: [params.yaml]
trees:
  harvest_no_persistence:
    description: "Algorithm 1 without persistence: T_max = 0, abort at the first miss"
    root:
      Subtree: {tree: harvest, name: Harvest, params: {T_max: 0}}
