"""The filter's pluggable parts meet their Protocols (hmmapf_ros.filters.protocols)."""

import numpy as np

from helpers.cone_scenes import ConeScene, shipped_model
from hmmapf_ros.body import default_body_shape
from hmmapf_ros.filters import FilterSettings, make_filter
from hmmapf_ros.filters.protocols import Likelihood, Propagator, StateSpace
from hmmapf_ros.likelihood import WeightingSettings
from hmmapf_ros.tracking.tracker import FrameLikelihood


def test_the_shipped_parts_are_what_the_filter_plugs_in():
    model = shipped_model()
    scene = ConeScene('07_01', n_frames=1, n_cameras=2)
    for kind in ('apf', 'hmm_apf'):
        filt = make_filter(model, default_body_shape(), FilterSettings(kind=kind),
                           np.random.default_rng(0), n_cameras=2)
        assert isinstance(filt.space, StateSpace) and isinstance(filt.propagator, Propagator)
        states = filt.space.from_poses(scene.poses[:1])
        assert states.shape == (1, filt.space.dim) and filt.space.angle_mask.shape == (
            filt.space.dim,)
        moved, _ = filt.propagator.propagate(np.repeat(states, 4, axis=0), 1.0,
                                             np.random.default_rng(1))
        assert moved.shape == (4, filt.space.dim)
        assert filt.space.to_poses(moved).shape == (4, 31)
    likelihood = FrameLikelihood(default_body_shape(), scene.evidence[0], WeightingSettings())
    assert isinstance(likelihood, Likelihood)
    assert likelihood(scene.poses[:1]).shape == (1,)
    assert not isinstance(object(), StateSpace) and not isinstance(object(), Propagator)
