"""Steps IV and V: choosing the next affordance, by the operator or by a named policy, with the
memory of failed grasps."""

from affordgrasp.selection._memory import FailedGrasp, FailureMemory
from affordgrasp.selection._policies import (
    FLAT_PART,
    ClearanceAware,
    HighestFirst,
    SelectionContext,
    SelectionPolicy,
    get_policy,
    is_executable,
    only_flat_parts,
    policy_names,
    register_policy,
)

__all__ = [
    "FLAT_PART",
    "ClearanceAware",
    "FailedGrasp",
    "FailureMemory",
    "HighestFirst",
    "SelectionContext",
    "SelectionPolicy",
    "get_policy",
    "is_executable",
    "only_flat_parts",
    "policy_names",
    "register_policy",
]
