"""Sequences rendered from OUR cone model (render-and-recover tests of the trackers).

The evidence is exact: silhouettes are the rasterised cones, edges the edge map of a flat
rendering. What a tracker gets wrong on these comes from the filter, not from the images.
"""

from pathlib import Path

import cv2
import numpy as np

from hmmapf_ros.activity.model_file import ActivityModel
from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.camera import Camera
from hmmapf_ros.evidence import CameraEvidence, edge_map
from hmmapf_ros.mocap.dataset import load_motion_dataset
from hmmapf_ros.render.cone_raster import rasterise_silhouette, render_cone_image
from hmmapf_ros.render.placement import place_trial

DATA = Path(__file__).resolve().parents[2] / 'hmmapf_ros' / 'data'
WIDTH, HEIGHT = 320, 240


def shipped_model(name='walk_unknown.npz'):
    """The shipped activity model (trained without the held-out trials)."""
    return ActivityModel.load(DATA / name)


class ConeScene:
    """A held-out trial's first frames seen by cameras around the walk, as cone renderings.

    ``placement`` (a :class:`hmmapf_ros.render.placement.WalkPlacement`) turns, bends or
    re-times the walk first; the cameras stay where they are relative to the world's axes.
    ``pose_offset`` (31,) is added to every pose (a person whose mean pose differs).
    """

    def __init__(self, trial_name='07_01', n_frames=60, n_cameras=2, placement=None,
                 pose_offset=None):
        dataset = load_motion_dataset()
        trial = dataset.trials[trial_name]
        if placement is None:
            self.poses = trial.poses[:n_frames]
        else:
            self.poses = place_trial(trial, placement, n_frames).poses
        if pose_offset is not None:          # another person: the same walk, another mean pose
            self.poses = self.poses + np.asarray(pose_offset, dtype=np.float64)
        self.shape = default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))
        if placement is not None and placement.body_scale != 1.0:
            self.shape = self.shape.scaled(placement.body_scale)
        centre = self.poses[:, 3:6].mean(axis=0)
        centre[2] = 0.9
        k = [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]]
        eyes = [(3.5, 0.5, 1.2), (-0.5, 3.5, 1.2), (-3.5, -0.5, 1.2), (0.5, -3.5, 1.2)]
        self.cameras = [Camera.look_at(f'cam{i}', k, np.zeros(5), WIDTH, HEIGHT,
                                       eye=centre + np.array(eye), target=centre)
                        for i, eye in enumerate(eyes[:n_cameras])]
        self.background = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
        self.evidence = [self.evidence_at(pose) for pose in self.poses]
        self.true_markers = forward_kinematics(self.poses, self.shape).markers

    def evidence_at(self, pose):
        """Exact evidence of one pose in every camera."""
        out = []
        for camera in self.cameras:
            silhouette = rasterise_silhouette(pose, self.shape, camera).astype(np.float32)
            image = render_cone_image(pose, self.shape, camera, self.background)
            edges = edge_map(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
            out.append(CameraEvidence(camera, silhouette, edges))
        return out


def marker_error_mm(markers, truth):
    """Mean Euclidean distance over the 15 markers, mm."""
    return float(np.linalg.norm(markers - truth, axis=-1).mean() * 1000.0)


def textured_background(rng, width=WIDTH, height=HEIGHT):
    """A smooth random texture (uint8 BGR) that the cones' flat colours never match."""
    grey = cv2.resize(rng.uniform(60, 200, (height // 12, width // 12)), (width, height),
                      interpolation=cv2.INTER_CUBIC)
    return np.clip(grey[:, :, None] + rng.uniform(-6, 6, size=3), 0, 255).astype(np.uint8)


def noisy(rng, image, sigma=2.0):
    """The image with Gaussian sensor noise (uint8)."""
    noise = rng.standard_normal(image.shape).astype(np.float32) * np.float32(sigma)
    return np.clip(image + noise, 0, 255).astype(np.uint8)
