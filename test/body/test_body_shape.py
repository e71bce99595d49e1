"""BodyShape: the default file, the YAML round trip and validation errors."""

import numpy as np
import pytest
import yaml

from hmmapf_ros.body import BodyShape, default_body_shape, LENGTH_KEYS
from hmmapf_ros.errors import ConfigError


def test_default_shape_is_plausible():
    s = default_body_shape()
    assert s.lengths_m.shape == (18,)
    assert s.radii_m.shape == (10, 2)
    assert s.scales.shape == (10, 2)
    # an adult: hip-to-ankle 0.7-0.95 m, pelvis-to-head-top 0.6-0.85 m
    assert 0.7 < s.lengths_m[2] + s.lengths_m[3] < 0.95
    assert 0.6 < s.lengths_m[0] + s.lengths_m[17] < 0.85
    np.testing.assert_array_equal(s.lengths_m[[4, 8, 12, 16]], 0.0)
    np.testing.assert_allclose(
        s.cone_axis_lengths_m,
        s.lengths_m[[0, 2, 3, 6, 7, 10, 11, 14, 15, 17]] * [1, 1, 1, 1, 1, -1, -1, -1, -1, 1],
        rtol=0, atol=0)
    assert s.cone_axis_lengths_m[5] == -s.lengths_m[10]


def test_yaml_round_trip(tmp_path, rng):
    s = BodyShape(lengths_m=rng.uniform(0.05, 0.5, 18), radii_m=rng.uniform(0.01, 0.2, (10, 2)),
                  scales=rng.uniform(0.5, 1.5, (10, 2)))
    path = tmp_path / 'shape.yaml'
    s.to_yaml(path)
    back = BodyShape.from_yaml(path)
    np.testing.assert_array_equal(back.lengths_m, s.lengths_m)
    np.testing.assert_array_equal(back.radii_m, s.radii_m)
    np.testing.assert_array_equal(back.scales, s.scales)
    doc = yaml.safe_load(path.read_text())
    assert doc['format'] == 'hmmapf_ros/body_shape' and doc['version'] == 1
    assert doc['lengths_m']['left_thigh'] == s.lengths_m[2]
    assert doc['cones']['head']['scale_x'] == s.scales[9, 0]


def test_arrays_are_read_only_and_with_lengths():
    s = default_body_shape()
    with pytest.raises(ValueError):
        s.lengths_m[0] = 1.0
    t = s.with_lengths(s.lengths_m * 2.0)
    np.testing.assert_allclose(t.lengths_m, 2.0 * s.lengths_m, rtol=0, atol=0)
    np.testing.assert_array_equal(t.radii_m, s.radii_m)


def _write(tmp_path, doc):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return path


@pytest.mark.parametrize('mutate, message', [
    (lambda d: d['lengths_m'].pop('left_thigh'), 'lengths_m.left_thigh is missing'),
    (lambda d: d['lengths_m'].update(left_thigh=-0.1), r'lengths_m\[2\] \(left_thigh\)'),
    (lambda d: d['lengths_m'].update(left_thigh='long'), 'must be a number'),
    (lambda d: d['lengths_m'].update(tail=0.3), 'unknown keys in lengths_m'),
    (lambda d: d['cones']['head'].pop('scale_y'), 'cones.head.scale_y is missing'),
    (lambda d: d['cones']['torso'].update(radius_distal_m=0.0), r'radii_m\[0, 1\] \(torso\)'),
    (lambda d: d['cones']['left_calf'].update(scale_x=float('nan')), 'finite'),
    (lambda d: d['cones'].pop('left_forearm'), 'cones.left_forearm must be a mapping'),
    (lambda d: d.update(format='something_else'), 'format must be'),
    (lambda d: d.update(version=7), 'unsupported version 7'),
])
def test_yaml_validation_errors(tmp_path, mutate, message):
    doc = default_body_shape().to_dict()
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(ConfigError, match=message) as info:
        BodyShape.from_yaml(path)
    assert str(path) in str(info.value)


def test_unreadable_and_non_yaml(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        BodyShape.from_yaml(tmp_path / 'missing.yaml')
    with pytest.raises(ConfigError, match='not valid YAML'):
        BodyShape.from_yaml(_write(tmp_path, 'a: [1, 2\n'))
    with pytest.raises(ConfigError, match='mapping at the top level'):
        BodyShape.from_yaml(_write(tmp_path, '- 1\n- 2\n'))


def test_constructor_validation():
    s = default_body_shape()
    with pytest.raises(ConfigError, match=r'lengths_m must have shape \(18,\)'):
        BodyShape(lengths_m=np.ones(17), radii_m=s.radii_m, scales=s.scales)
    with pytest.raises(ConfigError, match=r'scales must have shape \(10, 2\)'):
        BodyShape(lengths_m=s.lengths_m, radii_m=s.radii_m, scales=np.ones((10, 3)))
    lengths = s.lengths_m.copy()
    lengths[16] = -1.0
    with pytest.raises(ConfigError, match='right_hand, unused'):
        BodyShape(lengths_m=lengths, radii_m=s.radii_m, scales=s.scales)
    assert LENGTH_KEYS[17] == 'head'
