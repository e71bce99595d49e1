"""The C weighting function (hmmapf_ros.native) against the numpy one, and how it is chosen."""

from dataclasses import replace
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hmmapf_ros import native
from hmmapf_ros.body import default_body_shape, forward_kinematics, JointLimits
from hmmapf_ros.camera import Camera
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.evidence import CameraEvidence
from hmmapf_ros.likelihood import FrameWeighting, resolve_backend, weighting_terms, \
    WeightingSettings
from hmmapf_ros.render.cone_raster import rasterise_silhouette
from hmmapf_ros.tracking import FrameLikelihood

SHAPE = default_body_shape()
POSE = np.array([0.0, 0.0, 0.3, 0.1, -0.05, 0.95, 0.0, 0.3, 0.0, -0.5, 0.0, -0.2, 0.0, -0.2,
                 0.0, 0.0, 0.25, -1.466, 0.0, -0.4, 0.0, 0.0, 0.25, 1.466, 0.0, -0.3, 0.0,
                 0.0, 0.0, 0.0, 0.0])
WIDTH, HEIGHT = 200, 150

pytestmark = pytest.mark.skipif(
    not native.available() and os.environ.get('HMMAPF_NATIVE', '1') == '0',
    reason='native weighting disabled by HMMAPF_NATIVE=0')


def _evidence(rng):
    """Three cameras (plumb_bob, rational, fisheye) whose maps are the model plus noise."""
    k = [[180.0, 0.0, 100.0], [0.0, 180.0, 75.0], [0.0, 0.0, 1.0]]
    cameras = [
        Camera.look_at('a', k, [0.05, -0.02, 0.001, -0.001, 0.003], WIDTH, HEIGHT,
                       eye=(3.0, 0.8, 1.3), target=(0.1, -0.05, 0.9)),
        Camera.look_at('b', k, [0.04, -0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.002], WIDTH, HEIGHT,
                       eye=(-0.8, 3.0, 1.2), target=(0.1, -0.05, 0.9)),
        Camera.look_at('c', [[120.0, 0.4, 101.0], [0.0, 121.0, 74.0], [0.0, 0.0, 1.0]],
                       [0.03, -0.01, 0.004, -0.001], WIDTH, HEIGHT, eye=(-2.0, -1.8, 1.6),
                       target=(0.1, -0.05, 0.9), distortion_model='equidistant'),
    ]
    evidence = []
    for cam in cameras:
        sil = rasterise_silhouette(POSE, SHAPE, cam).astype(np.float32)
        sil = np.clip(sil + rng.uniform(-0.3, 0.3, sil.shape), 0, 1).astype(np.float32)
        edges = rng.uniform(0, 1, sil.shape).astype(np.float32)
        evidence.append(CameraEvidence(cam, sil, edges))
    return evidence


def _poses(rng, evidence, n=300):
    poses = POSE + rng.normal(scale=0.15, size=(n, 31))
    poses[::5, 3:6] += rng.normal(scale=1.5, size=(len(poses[::5]), 3))   # partly or not seen
    eye = evidence[0].camera.t_world_cam
    poses[1, 3:6] = eye + [0.0, 0.0, -0.3]                                 # straddling the camera
    poses[2, 3:6] = eye - 2.0 * evidence[0].camera.R_world_cam[:, 2]       # behind it
    poses[3, 9] = np.nan
    poses[4, 4] = np.inf
    poses[6, 5] = 2e4                                                      # farther than allowed
    poses[7, 16] = -1.0                                                    # arm into the torso
    return poses


SETTINGS = [
    WeightingSettings(),
    WeightingSettings(interpolation='bilinear'),
    WeightingSettings(gamma=3.0, use_edges=False),
    WeightingSettings(gamma=2.0, g_x_method='union', n_axial=5, n_across=3, n_edge=4),
    WeightingSettings(gamma=2.0, g_x_method='union', interpolation='bilinear'),
    WeightingSettings(gamma=2.0, interpolation='bilinear', reject_self_intersection=False),
    WeightingSettings(gamma=4.0, ratio_mode='multiply', use_limits=False),
    WeightingSettings(n_axial=1, n_across=1, n_edge=2, gamma=0.5),
]


def test_the_built_package_has_the_native_library():
    # scripts/test.sh tests the colcon install, which must carry the compiled library; a
    # silent fallback to numpy would cost the speed targets without failing anything else.
    assert native.available(), native.unavailable_reason()
    assert resolve_backend('auto') == 'native'
    assert native.library_path()


def test_cone_frames_agree_with_forward_kinematics(rng):
    poses = rng.uniform(-np.pi, np.pi, size=(200, 31))
    poses[:, 3:6] = rng.normal(size=(200, 3))
    R, t = native.cone_frames(poses, SHAPE)
    geometry = forward_kinematics(poses, SHAPE)
    np.testing.assert_allclose(R, geometry.R_world_part, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t, geometry.t_world_part, rtol=0, atol=1e-12)


@pytest.mark.parametrize('settings', SETTINGS)
def test_every_term_agrees_with_numpy(rng, settings):
    evidence = _evidence(rng)
    poses = _poses(rng, evidence)
    limits = JointLimits(lower=POSE - 0.35, upper=POSE + 0.35)
    fast = weighting_terms(poses, SHAPE, evidence, settings, limits, backend='native')
    ref = weighting_terms(poses, SHAPE, evidence, settings, limits, backend='numpy')
    np.testing.assert_array_equal(fast.valid, ref.valid)
    assert 30 < ref.valid.sum() < len(poses) - 10          # both kinds are exercised
    np.testing.assert_array_equal(np.isfinite(fast.log_weights), np.isfinite(ref.log_weights))
    ok = np.isfinite(ref.log_weights)
    np.testing.assert_allclose(fast.log_weights[ok], ref.log_weights[ok], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.log_weights[~ok], ref.log_weights[~ok])
    for name in ('silhouette_error', 'edge_error', 'g_x', 'W'):
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.shape == b.shape == (len(poses), len(evidence))
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=0, atol=1e-9,
                                   err_msg=name)
    np.testing.assert_array_equal(fast.g_z, ref.g_z)


def test_one_camera_and_empty_input(rng):
    evidence = _evidence(rng)[:1]
    poses = _poses(rng, evidence, 50)
    for settings in (WeightingSettings(), WeightingSettings(gamma=1.0)):
        fast = FrameWeighting(SHAPE, evidence, settings, backend='native')
        ref = FrameWeighting(SHAPE, evidence, settings, backend='numpy')
        assert fast.backend == 'native' and ref.backend == 'numpy'
        a, b = fast(poses), ref(poses)
        np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
        np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=0, atol=1e-9)
        assert fast(np.zeros((0, 31))).shape == (0,)
        assert fast(POSE).shape == (1,)


def test_the_tracker_pipeline_uses_the_native_backend(rng):
    likelihood = FrameLikelihood(SHAPE, _evidence(rng), WeightingSettings())
    assert likelihood.weighting.backend == 'native'


def test_backend_choice_is_validated():
    with pytest.raises(ConfigError, match='backend must be one of'):
        resolve_backend('fortran')
    assert resolve_backend('numpy') == 'numpy'


def test_disabled_native_falls_back_to_numpy():
    """HMMAPF_NATIVE=0 (in a fresh interpreter: the choice is made once per process)."""
    code = (
        'from hmmapf_ros import native\n'
        'from hmmapf_ros.errors import ConfigError\n'
        'from hmmapf_ros.likelihood import resolve_backend\n'
        'assert not native.available()\n'
        'assert "HMMAPF_NATIVE=0" in native.unavailable_reason()\n'
        'assert resolve_backend("auto") == "numpy"\n'
        'try:\n'
        '    resolve_backend("native")\n'
        'except ConfigError as exc:\n'
        '    assert "HMMAPF_NATIVE=0" in str(exc)\n'
        'else:\n'
        '    raise SystemExit("native was not refused")\n'
        'print("ok")\n')
    out = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         env={**os.environ, 'HMMAPF_NATIVE': '0'}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'ok'


def test_a_missing_library_is_reported(tmp_path):
    code = ('from hmmapf_ros import native\n'
            'assert not native.available()\n'
            'print(native.unavailable_reason())\n')
    missing = tmp_path / 'libnothing.so'
    out = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         env={**os.environ, 'HMMAPF_NATIVE_LIBRARY': str(missing)}, timeout=120)
    assert out.returncode == 0, out.stderr
    assert str(missing) in out.stdout


def test_the_call_releases_the_gil(rng):
    """Python threads keep running while the C weighting function works (ctypes CDLL)."""
    evidence = _evidence(rng)
    poses = POSE + rng.normal(scale=0.05, size=(40000, 31))
    weighting = FrameWeighting(SHAPE, evidence, WeightingSettings(), backend='native')
    window = {}

    def work():
        window['start'] = time.perf_counter()
        weighting(poses)
        window['end'] = time.perf_counter()

    worker = threading.Thread(target=work)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    start, end = window['start'], window['end']
    inside = [t for t in ticks if start < t < end]
    # With the GIL held the main thread could run only for one switch interval (5 ms) before
    # the call; released, it runs throughout.
    assert end - start > 0.05
    assert inside and inside[-1] - inside[0] > 0.5 * (end - start)


def test_cone_quads_agree_with_numpy(rng):
    from hmmapf_ros.likelihood import cone_quads
    evidence = _evidence(rng)
    poses = _poses(rng, evidence, 100)
    poses = poses[np.all(np.isfinite(poses), axis=1) & (np.abs(poses[:, 5]) < 1e3)]
    for ev in evidence:
        quads, visible = native.cone_quads(poses, SHAPE, ev.camera)
        ref_quads, ref_visible = cone_quads(forward_kinematics(poses, SHAPE), SHAPE, ev.camera)
        np.testing.assert_array_equal(visible, ref_visible)
        assert 0 < visible.sum() < visible.size
        # (corners of cones grazing the camera lie far out, where only relative rounding holds)
        np.testing.assert_allclose(quads[visible], ref_quads[visible], rtol=1e-12, atol=1e-9)
        assert np.all(quads[~visible] == -1e7)


def test_find_beta_agrees_with_numpy(rng):
    from hmmapf_ros.filters.annealing import find_beta, survival_rate
    for trial in range(300):
        n = int(rng.integers(2, 300))
        log_w = -rng.gamma(2.0, 10.0 ** rng.uniform(-4, 2), size=n)
        log_w[rng.random(n) < rng.uniform(0, 0.3)] = -np.inf
        target = float(rng.choice([0.2, 0.5, 0.8]))
        fast = find_beta(log_w, target, backend='native')
        ref = find_beta(log_w, target, backend='numpy')
        assert fast == pytest.approx(ref, rel=1e-9, abs=1e-12), (trial, fast, ref)
        if 0.0 < ref < 1000.0:
            assert abs(survival_rate(log_w, fast) - target) < 2e-4


def test_many_samples_per_cone(rng):
    evidence = _evidence(rng)
    poses = _poses(rng, evidence, 20)
    settings = WeightingSettings(n_axial=90, n_across=60, n_edge=300)   # 5400 samples a cone
    fast = weighting_terms(poses, SHAPE, evidence, settings, backend='native').log_weights
    ref = weighting_terms(poses, SHAPE, evidence, settings, backend='numpy').log_weights
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(fast[ok], ref[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize('settings', [WeightingSettings(), SETTINGS[3], SETTINGS[4]])
def test_threads_give_the_one_thread_result(rng, settings):
    evidence = _evidence(rng)
    poses = _poses(rng, evidence, 1000)
    limits = JointLimits(lower=POSE - 0.35, upper=POSE + 0.35)
    one = weighting_terms(poses, SHAPE, evidence, replace(settings, n_threads=1), limits,
                          backend='native')
    for n_threads in (2, 3, 7):
        many = weighting_terms(poses, SHAPE, evidence, replace(settings, n_threads=n_threads),
                               limits, backend='native')
        for name in ('log_weights', 'valid', 'silhouette_error', 'edge_error', 'g_x', 'W'):
            np.testing.assert_array_equal(getattr(many, name), getattr(one, name),
                                          err_msg=f'{name}, {n_threads} threads')


def test_rows_are_split_into_contiguous_ranges():
    assert native.split_rows(1000, 3) == [(0, 333), (333, 666), (666, 1000)]
    assert native.split_rows(100, 4, min_rows=40) == [(0, 50), (50, 100)]
    assert native.split_rows(10, 4, min_rows=64) == [(0, 10)]
    assert native.split_rows(0, 2) == [(0, 0)]
    for n, k in ((1000, 7), (129, 2), (5000, 16)):
        ranges = native.split_rows(n, k)
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
        sizes = [b - a for a, b in ranges]
        assert max(sizes) - min(sizes) <= 1 and len(ranges) <= k


def test_n_threads_is_validated_and_resolved():
    with pytest.raises(ConfigError, match='n_threads must be an integer >= 0'):
        WeightingSettings(n_threads=-1)
    assert WeightingSettings(n_threads=3).threads == 3
    assert WeightingSettings().threads == len(os.sched_getaffinity(0))
