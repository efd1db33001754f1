# Counter-example to Section III-C: the harvest order (and each target) is planned once from the
# first scan, with no redetection or reranking after each pick.
include: [params.yaml]
trees:
  harvest_fixed_order:
    description: "Algorithm 1 with a fixed initial order: no replanning after each pick"
    root:
      Subtree: {tree: harvest, name: Harvest, params: {select_tree: select_fixed}}

  select_fixed:
    description: "Plan the order once from the first scan, then take its next fruit"
    root:
      Sequence:
        name: SelectFromPlan
        memory: true
        children:
          - OneShot:
              name: PlanOnce
              policy: on_successful_completion
              child:
                Sequence:
                  name: FirstScan
                  memory: true
                  children:
                    - Subtree: {tree: perceive}
                    - PlanOrder: {w_o: $w_o, w_d: $w_d, standoff: $standoff, workspace_diameter: $workspace_diameter}
          - NextInOrder
