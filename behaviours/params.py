"""Parameter declarations shared by several leaves (defaults: :mod:`harvest_bt.method.params`, docs/design.md §4)."""

from harvest_bt.method.params import PERSISTENCE, SCHEDULING
from harvest_bt.tree.spec import ParamInfo

STANDOFF = ParamInfo(float, required=False, default_value=SCHEDULING.standoff, minimum=0.0, maximum=0.5,
                     description="pre-grasp standoff from the harvest point along the approach (m)")
WORKSPACE_DIAMETER = ParamInfo(float, required=False, default_value=SCHEDULING.workspace_diameter, minimum=0.1,
                               description="workspace diameter normalising the travel distance of eq. (8) (m)")
TAU_P = ParamInfo(float, required=False, default_value=PERSISTENCE.tau_p, minimum=0.0,
                  description="association distance threshold τ_p of eq. (10) (m)")
