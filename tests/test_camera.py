"""Camera conventions: intrinsics, the camera-to-world pose, back-projection."""
import math

import numpy as np
import pytest

from navfusion.camera import Intrinsics, backproject, camera_to_world


@pytest.mark.parametrize("heading,tilt", [(0.0, 0.0), (0.7, 0.3), (-2.5, -0.1), (math.pi, 0.5)])
def test_camera_to_world_is_a_rigid_transform_with_opencv_axes(heading, tilt):
    T = camera_to_world(1.0, -2.0, heading, 0.88, tilt)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    forward = R[:, 2]
    np.testing.assert_allclose(forward, [math.cos(heading) * math.cos(tilt),
                                         math.sin(heading) * math.cos(tilt), -math.sin(tilt)], atol=1e-12)
    assert R[2, 0] == pytest.approx(0.0)          # image x axis stays horizontal
    assert R[2, 1] < 0                            # image y axis points down
    np.testing.assert_allclose(T[:3, 3], [1.0, -2.0, 0.88])


def test_backproject_principal_ray_and_corners():
    intr = Intrinsics.from_hfov(9, 7, 90.0)
    assert intr.fx == pytest.approx(4.5) and (intr.cx, intr.cy) == (4.0, 3.0)
    depth = np.full((7, 9), 2.0, np.float32)
    pts = backproject(depth, intr, camera_to_world(0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(pts[3, 4], [2.0, 0.0, 1.0], atol=1e-6)   # straight ahead along +x
    assert pts[3, 0, 1] > 0 and pts[3, 8, 1] < 0                       # left column -> +y (left)
    assert pts[0, 4, 2] > 1.0 and pts[6, 4, 2] < 1.0                   # top row -> up


def test_bad_intrinsics_raise():
    for args in [(0, 10), (10, -1)]:
        with pytest.raises(ValueError):
            Intrinsics.from_hfov(*args)
    with pytest.raises(ValueError):
        Intrinsics.from_hfov(10, 10, 180.0)
    with pytest.raises(ValueError):
        backproject(np.zeros((3, 3), np.float32), Intrinsics.from_hfov(4, 3), np.eye(4))
