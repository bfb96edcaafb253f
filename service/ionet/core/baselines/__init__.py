"""The paper's baselines (Sec. 5) and the table every evaluated method is looked up in."""

from ionet.core.baselines.base import Method, on_grid, pose_indices
from ionet.core.baselines.methods import METHODS, get_method, method_names, register
from ionet.core.baselines.pdr import pdr
from ionet.core.baselines.sins import sins
from ionet.core.baselines.still import still

register("still", still)
register("pdr", pdr)
register("sins", sins)
# Imported on first use: baselines-only evaluations need no model files.
register("ionet", "ionet.core.baselines.ionet_method:ionet")

__all__ = [
    "METHODS",
    "Method",
    "get_method",
    "method_names",
    "on_grid",
    "pdr",
    "pose_indices",
    "register",
    "sins",
    "still",
]
