from __future__ import annotations

from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.io import PointCloud
from affordgrasp.perception._preprocess import PreprocessConfig, _preprocess
from affordgrasp.perception._segment import SegmentationConfig, _segment
from affordgrasp.perception._types import Segmentation


def segment_frame(
    cloud_camera: PointCloud,
    T_robot_camera: SE3,
    box: BoxSpec,
    *,
    preprocess_config: PreprocessConfig | None = None,
    segmentation_config: SegmentationConfig | None = None,
) -> Segmentation:
    """Step I for one camera frame: :func:`preprocess`, then :func:`segment`.

    When the outlier radius equals the cluster tolerance (the defaults), the neighbour pairs
    found for outlier removal are reused by the segmentation, so the frame needs one kd-tree.

    Args:
        cloud_camera: Cloud in the camera frame (OpenCV axes), m.
        T_robot_camera: Camera frame to robot frame.
        box: Inner volume of the box, robot frame.
        preprocess_config: Defaults to ``PreprocessConfig()``.
        segmentation_config: Defaults to ``SegmentationConfig()``.

    Raises:
        EmptyCloudError: The frame holds no finite point with positive depth.
        BoxEmptyError: Nothing is left inside the box.
    """
    pcfg = PreprocessConfig() if preprocess_config is None else preprocess_config
    scfg = SegmentationConfig() if segmentation_config is None else segmentation_config
    cloud_robot, graph = _preprocess(cloud_camera, T_robot_camera, box, pcfg)
    return _segment(cloud_robot, T_robot_camera.translation.copy(), scfg, graph)
