"""The work cell: a table with the cluttered source box, a second table with the empty target box,
the head RGB-D camera (ARMAR-6's, or a stand-in), and objects dropped in and settled by physics.

``build_scene(objects, seed=...)`` gives a settled :class:`Cell`; ``Cell.object_states()`` is
simulator ground truth, used only to judge outcomes and for scene.json.
"""

from affordgrasp.sim.cell._build import (
    ROBOT_PREFIX,
    SOURCE_BOX,
    STANDIN_CAMERA,
    TARGET_BOX,
    R_robot_opencv,
    build_cell_spec,
)
from affordgrasp.sim.cell._cell import (
    IN_BOX_ABOVE,
    IN_BOX_BELOW,
    Cell,
    DropRecord,
    ObjectState,
    SettleResult,
    build_scene,
    in_box,
)
from affordgrasp.sim.cell._config import (
    DEFAULT_SOURCE_BOX,
    DEFAULT_TARGET_BOX,
    CellConfig,
    SettleConfig,
)

__all__ = [
    "DEFAULT_SOURCE_BOX",
    "DEFAULT_TARGET_BOX",
    "IN_BOX_ABOVE",
    "IN_BOX_BELOW",
    "ROBOT_PREFIX",
    "SOURCE_BOX",
    "STANDIN_CAMERA",
    "TARGET_BOX",
    "Cell",
    "CellConfig",
    "DropRecord",
    "ObjectState",
    "R_robot_opencv",
    "SettleConfig",
    "SettleResult",
    "build_cell_spec",
    "build_scene",
    "in_box",
]
