"""Camera.pixel_rays is the inverse of Camera.project (distortion included)."""

import numpy as np

from hmmapf_ros.camera import Camera


def test_rays_through_projected_points_pass_through_them(rng):
    k = [[520.0, 0.0, 318.0], [0.0, 515.0, 243.0], [0.0, 0.0, 1.0]]
    d = [-0.12, 0.05, 0.001, -0.0015, 0.0]
    camera = Camera.look_at('cam', k, d, 640, 480, eye=(3.0, -2.0, 2.2), target=(0.0, 0.0, 1.0))
    points = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0], size=(200, 3))
    uv, in_front = camera.project(points)
    assert in_front.all()
    origins, directions = camera.pixel_rays(uv)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(origins, np.tile(camera.t_world_cam, (200, 1)), rtol=0, atol=0)
    offsets = points - origins
    along = np.einsum('ij,ij->i', offsets, directions)
    distance = np.linalg.norm(offsets - along[:, None] * directions, axis=1)
    assert np.all(along > 0)
    assert distance.max() < 1e-6            # metres, at 2-5 m from the camera
