"""Node parameters: declared from the settings dataclasses, and config/*.yaml generated from them."""

import pytest
import yaml

from hmmapf_ros.bags.playback import PlayerSettings
from hmmapf_ros.bags.recording import RecorderSettings
from hmmapf_ros.errors import ConfigError
from hmmapf_ros.tracking.live import LiveSettings
from hmmapf_ros.ros.node_parameters import (
    EvidenceNodeSettings, NODE_TABLES, PLAYER_PARAMETERS, TRACKER_PARAMETERS, TrackerNodeSettings)
from hmmapf_ros.ros.parameters import (
    apply_values, config_yaml, field_default, main, refusal, with_value)
from hmmapf_ros.tracking.scheduler import QueueSettings
from hmmapf_ros.ros.sync import SyncSettings
from helpers.paths import REPO
from helpers.ros import require_built_package

# A valid instance of every settings root (the player and recorder have required fields).
BASES = {LiveSettings: LiveSettings(), TrackerNodeSettings: TrackerNodeSettings(),
         QueueSettings: QueueSettings(), SyncSettings: SyncSettings(),
         PlayerSettings: PlayerSettings(bag='some.mcap'),
         RecorderSettings: RecorderSettings(out='/tmp/x', topics=('/a',)),
         EvidenceNodeSettings: EvidenceNodeSettings()}
ALL_SPECS = [s for specs, _, _ in NODE_TABLES.values() for s in specs]


@pytest.mark.parametrize('node', sorted(NODE_TABLES))
def test_the_config_file_is_the_declarations(node):
    specs, preamble, file_name = NODE_TABLES[node]
    text = (REPO / 'config' / file_name).read_text()
    assert text == config_yaml(specs, preamble), \
        'regenerate with: python -m hmmapf_ros.ros.parameters --write'
    values = yaml.safe_load(text)['/**']['ros__parameters']
    assert list(values) == [s.name for s in specs]
    assert values == {s.name: s.default for s in specs}
    assert main(['--check', '--config-dir', str(REPO / 'config')]) == 0


@pytest.mark.parametrize('spec', ALL_SPECS, ids=lambda s: s.name)
def test_every_declared_value_is_one_the_settings_accept(spec):
    base = BASES[spec.root]
    assert spec.default == field_default(spec.root, spec.path) or \
        spec.default == list(field_default(spec.root, spec.path))
    if spec.required:
        with pytest.raises(ConfigError):
            with_value(base, spec.path, spec.default)
    else:
        with_value(base, spec.path, spec.default)
    for value in spec.range or ():
        assert refusal(spec, value, base) is None, (spec.name, value)
    for value in spec.choices or ():
        assert refusal(spec, value, base) is None, (spec.name, value)


def test_defaults_come_from_the_dataclasses():
    by_name = {s.name: s for s in TRACKER_PARAMETERS}
    assert by_name['n_particles'].default == LiveSettings().tracker.filter.n_particles == 40
    assert by_name['evidence_scale'].default == LiveSettings().evidence.scale == 0.5
    assert by_name['sync_slop_s'].default == SyncSettings().slop_s
    assert by_name['max_wait_s'].default == QueueSettings().max_wait_s
    assert by_name['survival_rate'].source == 'LiveSettings.tracker.filter.survival_rate'
    assert {s.name: s.default for s in PLAYER_PARAMETERS}['topics'] == []


def test_values_become_settings_and_bad_ones_are_refused_with_the_reason():
    live = apply_values(LiveSettings(), TRACKER_PARAMETERS,
                        {'n_particles': 100, 'filter': 'apf', 'gamma': 5.0,
                         'evidence_scale': 0.25, 'cameras': ['a']})   # not LiveSettings': ignored
    assert live.tracker.filter.n_particles == 100 and live.tracker.filter.kind == 'apf'
    assert live.tracker.weighting.gamma == 5.0 and live.evidence.scale == 0.25
    node = apply_values(TrackerNodeSettings(), TRACKER_PARAMETERS,
                        {'cameras': ['left', 'right'], 'initial_pose': [0.5] * 31})
    assert node.cameras == ('left', 'right') and node.initial_pose == (0.5,) * 31
    with pytest.raises(ConfigError, match='cameras: .*distinct'):
        apply_values(TrackerNodeSettings(), TRACKER_PARAMETERS, {'cameras': ['a', 'a']})
    with pytest.raises(ConfigError, match='initial_pose: .*31'):
        apply_values(TrackerNodeSettings(), TRACKER_PARAMETERS, {'initial_pose': [0.0] * 30})
    by_name = {s.name: s for s in TRACKER_PARAMETERS}
    assert 'one of' in refusal(by_name['filter'], 'sir')
    assert '[2, 20000]' in refusal(by_name['n_particles'], 1)
    assert refusal(by_name['sync_slop_s'], 5.0) is not None
    assert 'no such file' in refusal(by_name['model_file'], '/nonexistent.npz',
                                     TrackerNodeSettings())
    assert refusal(by_name['cameras'], ['rig/left', 'cam0'], TrackerNodeSettings()) is None
    for bad in (['/rig/left'], ['rig//left'], ['rig/'], ['2cam'], ['rig/left-1']):
        assert 'relative ROS names' in refusal(by_name['cameras'], bad, TrackerNodeSettings())


INTEGER_RANGES = [s for s in ALL_SPECS if s.range is not None and isinstance(s.default, int)
                  and not isinstance(s.default, bool)]


@pytest.mark.ros
@pytest.mark.parametrize('spec', INTEGER_RANGES, ids=lambda s: s.name)
def test_each_integer_range_is_declared_to_rclpy_with_both_ends_and_no_more(spec):
    """Both ends of an integer range are accepted at start-up by a real rclpy node, as the
    generated config files state, and one past either end is refused."""
    require_built_package()
    import random
    import rclpy
    from rclpy.context import Context
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter
    from hmmapf_ros.ros.parameters import declare
    low, high = spec.range
    assert f'Range [{low}, {high}]' in config_yaml([spec], '')
    context = Context()
    rclpy.init(context=context, domain_id=random.SystemRandom().randint(101, 200))
    try:
        def declared(value):
            node = rclpy.create_node(
                'range_check', context=context, start_parameter_services=False,
                parameter_overrides=[Parameter(spec.name, Parameter.Type.INTEGER, value)])
            try:
                return declare(node, [spec])[spec.name]
            finally:
                node.destroy_node()

        assert declared(low) == low
        assert declared(high) == high
        for outside in (low - 1, high + 1):
            with pytest.raises(ParameterException):
                declared(outside)
    finally:
        rclpy.shutdown(context=context)


def test_frame_prefix_auto_is_the_namespace_and_any_other_value_is_kept():
    from hmmapf_ros.ros.node_parameters import resolve_frame_prefix, TrackerNodeSettings
    assert TrackerNodeSettings().frame_prefix == 'auto'
    assert resolve_frame_prefix('auto', '/') == ''
    assert resolve_frame_prefix('auto', '/left') == 'left/'
    assert resolve_frame_prefix('auto', '/rig/left') == 'rig/left/'
    assert resolve_frame_prefix('', '/left') == ''            # no prefix, on request
    assert resolve_frame_prefix('body_a/', '/left') == 'body_a/'


@pytest.mark.parametrize('name, ok', [('', True), ('robot_state_publisher', True),
                                      ('/left/robot_state_publisher', True), ('a/b', True),
                                      ('/', False), ('a//b', False), ('2rsp', False),
                                      ('rsp node', False)])
def test_the_robot_state_publisher_parameter_must_name_a_node(name, ok):
    from hmmapf_ros.ros.node_parameters import TrackerNodeSettings
    if ok:
        assert TrackerNodeSettings(robot_state_publisher=name).robot_state_publisher == name
    else:
        with pytest.raises(ConfigError, match='robot_state_publisher must name a node'):
            TrackerNodeSettings(robot_state_publisher=name)
