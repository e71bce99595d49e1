"""The rendered person: built on the CMU bones, covering the ground truth, not the cone model."""

import numpy as np
import pytest

from hmmapf_ros.body import default_body_shape, forward_kinematics
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.render.person import (
    build_person, PersonAppearance, skeleton_stature_m, subject_appearance,
)
from hmmapf_ros.camera.rig import load_rig
from hmmapf_ros.render.scene import SceneSettings
from hmmapf_ros.render.sequence import centre_trial, SequenceRenderer, subject_rng
from hmmapf_ros.render.synthetic import synthetic_walk_trial

QUIET = SceneSettings(noise_sigma=0.0, flicker_amplitude=0.0)


def _real_trial(name='07_01'):
    from hmmapf_ros.mocap.dataset import load_motion_dataset
    dataset = load_motion_dataset()
    trial = dataset.trials[name]
    return trial, default_body_shape().with_lengths(dataset.limb_lengths_m(trial.subject))


def _trials():
    synthetic = synthetic_walk_trial(90)
    yield 'synthetic', synthetic, default_body_shape()
    trial, shape = _real_trial()
    yield '07_01', trial, shape


@pytest.fixture(scope='module')
def rendered():
    """A few frames of each trial through the 4-camera rig at half resolution."""
    rig = load_rig().scaled(0.5)
    out = {}
    for name, trial, shape in _trials():
        centred = centre_trial(trial, 80)
        sequence = SequenceRenderer(centred, rig.cameras, rng=np.random.default_rng(1),
                                    n_background_frames=0, scene_settings=QUIET)
        frames = [sequence.render(k) for k in (0, 25, 50, 79)]
        out[name] = (rig, centred, shape, frames)
    return out


@pytest.mark.parametrize('name', ['synthetic', '07_01'])
def test_ground_truth_markers_project_inside_the_person(rendered, name):
    rig, _, _, frames = rendered[name]
    inside = total = 0
    for frame in frames:
        for cam, view in zip(rig.cameras, frame.views):
            uv, in_front = cam.project(frame.markers)
            pixel = np.round(uv).astype(int)
            ok = in_front & (pixel[:, 0] >= 0) & (pixel[:, 0] < cam.width) & \
                (pixel[:, 1] >= 0) & (pixel[:, 1] < cam.height)
            total += ok.sum()
            inside += view.person_mask[pixel[ok, 1], pixel[ok, 0]].sum()
    assert total >= 0.9 * 15 * len(frames) * len(rig.cameras)
    print(f'{name}: {inside}/{total} markers inside the person')
    assert inside >= 0.9 * total


@pytest.mark.parametrize('name', ['synthetic', '07_01'])
def test_the_person_is_not_the_cone_model(rendered, name):
    """The cone model at the ground-truth pose overlaps the person but does not reproduce it."""
    cone_raster = pytest.importorskip('hmmapf_ros.render.cone_raster')
    rig, _, shape, frames = rendered[name]
    ious = []
    for frame in frames:
        for cam, view in zip(rig.cameras, frame.views):
            cones = np.asarray(cone_raster.rasterise_silhouette(frame.pose, shape, cam)) > 0
            person = view.person_mask
            ious.append((cones & person).sum() / (cones | person).sum())
    mean = float(np.mean(ious))
    print(f'{name}: IoU of the person and the cone model at the true pose: mean {mean:.3f}, '
          f'min {min(ious):.3f}, max {max(ious):.3f}')
    assert 0.4 < mean < 0.9
    assert max(ious) < 0.95


def test_centring_moves_the_walk_through_the_middle():
    trial, shape = _real_trial('35_01')
    centred = centre_trial(trial)
    pelvis = centred.markers[:, 1]
    np.testing.assert_allclose(0.5 * (pelvis[0, :2] + pelvis[-1, :2]), 0.0, atol=1e-9)
    # Poses, markers and bones moved together: the fitted model still matches the markers.
    fitted = forward_kinematics(centred.poses, shape).markers
    assert np.median(np.linalg.norm(fitted - centred.markers, axis=-1)) < 0.03
    np.testing.assert_allclose(centred.bone_ends - trial.bone_ends, np.broadcast_to(
        centred.offset_m, trial.bone_ends.shape), atol=1e-5)
    assert centred.offset_m[2] == 0.0


def test_cutting_a_trial_checks_its_length():
    trial = synthetic_walk_trial(30)
    assert centre_trial(trial, 10, 20).n_frames == 10
    with pytest.raises(ConfigError, match='frames'):
        centre_trial(trial, 11, 20)


def test_subjects_differ_in_size_and_look():
    looks = {}
    for subject in ('07', '35', '39'):
        trial = _real_trial(f'{subject}_01')[0]
        stature = skeleton_stature_m(trial.bone_names, trial.bone_starts, trial.bone_ends)
        assert 1.4 < stature < 2.0
        looks[subject] = subject_appearance(subject, stature, subject_rng(subject))
    scales = [looks[s].size_scale for s in looks]
    assert len(set(np.round(scales, 4))) == 3
    # The same subject looks the same every time.
    again = subject_appearance('07', 1.6, subject_rng('07'))
    first = subject_appearance('07', 1.6, subject_rng('07'))
    np.testing.assert_array_equal(again.colours, first.colours)


def test_person_needs_the_cmu_bones():
    trial = synthetic_walk_trial(2)
    names = list(trial.bone_names)
    names[names.index('lhand')] = 'lpaw'
    with pytest.raises(ConfigError, match='lhand'):
        build_person(names, trial.bone_starts, trial.bone_ends, PersonAppearance())
    with pytest.raises(ConfigError, match='shape'):
        build_person(trial.bone_names, trial.bone_starts[:, :5], trial.bone_ends,
                     PersonAppearance())


def test_solids_follow_the_bones():
    trial = synthetic_walk_trial(3)
    solids = build_person(trial.bone_names, trial.bone_starts, trial.bone_ends,
                          PersonAppearance())
    femur = trial.bone_names.index('lfemur')
    np.testing.assert_allclose(solids.cone_a[:, 0], trial.bone_starts[:, femur], atol=1e-6)
    np.testing.assert_allclose(solids.cone_b[:, 0], trial.bone_ends[:, femur], atol=1e-6)
    # Ellipsoid frames are rotations.
    r = solids.ellipsoid_R
    np.testing.assert_allclose(np.swapaxes(r, -1, -2) @ r, np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-9)


@pytest.mark.parametrize('name', ['07_01', '35_01', '39_01'])
def test_background_subtraction_recovers_the_person(name):
    """Render and recover: the tracker's MOG2 silhouettes, learned from the empty-room frames
    (through JPEG, as in the default bag), match the renderer's person mask."""
    import cv2
    from hmmapf_ros.evidence.extractor import EvidenceExtractor
    trial, _ = _real_trial(name)
    rig = load_rig().subset(['cam0', 'cam1'])
    sequence = SequenceRenderer(centre_trial(trial, 90), rig.cameras,
                                rng=np.random.default_rng(2), n_background_frames=20)
    extractor = EvidenceExtractor(rig.cameras)

    def jpeg(image):
        data = cv2.imencode('.jpg', image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])[1]
        return cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1]
    ious = []
    for index in [*range(20), *range(20, sequence.n_frames, 35)]:
        frame = sequence.render(index)
        for cam, view in zip(rig.cameras, frame.views):
            if not frame.has_person:
                extractor.add_background_frame(cam.name, jpeg(view.image), 'rgb8')
                continue
            silhouette = extractor.silhouette(cam.name, jpeg(view.image), 'rgb8') > 0.5
            person = view.person_mask
            ious.append((silhouette & person).sum() / (silhouette | person).sum())
    print(f'{name}: MOG2 silhouette vs person mask IoU {np.round(ious, 3).tolist()}')
    assert len(ious) == 6 and min(ious) > 0.75
