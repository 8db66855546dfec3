"""One run configuration: the parameters `space-id demo` gives every node are those the
launch file gives, for every scenario and mode, and each is a parameter the node declares.

The launch file is run here without ROS 2's `launch` (not in the PyPI stack): its
`_graph(context)` is called with stand-ins for the launch classes that record what they
are given, so the test reads the very parameters a full install's `ros2 launch` would pass.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from space_id_bringup.demo import graph_parameters
from space_id_bringup.run_config import READER_LEAD, REALTIME_PRIORITY
from space_id_common.paths import config_dir, scenario_path
from space_id_common.scenario import load_scenario
from space_id_estimator.session import config_from, estimator_config

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml'))


class _Recorded:
    """A launch action's stand-in: keeps its keyword arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration:
    """LaunchConfiguration: `perform(context)` reads the launch arguments."""

    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context) -> str:
        return context[self.name]


def _launch_module(monkeypatch):
    """The launch file, imported with stand-ins for `launch`, `launch_ros`, lifecycle_msgs'
    transitions and the share directory (the source tree's config/)."""
    modules = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {name: _Recorded for name in (
            'DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler')},
        'launch.event_handlers': {'OnProcessExit': _Recorded},
        'launch.events': {'Shutdown': _Recorded, 'matches_action': lambda action: action},
        'launch.substitutions': {'LaunchConfiguration': _Configuration},
        'launch_ros': {},
        'launch_ros.actions': {'LifecycleNode': type('LifecycleNode', (_Recorded,), {}),
                               'Node': type('Node', (_Recorded,), {})},
        'launch_ros.event_handlers': {'OnStateTransition': _Recorded},
        'launch_ros.events': {},
        'launch_ros.events.lifecycle': {'ChangeState': _Recorded},
        'ament_index_python.packages': {
            'get_package_share_directory': lambda name: str(config_dir().parent)},
    }
    for name, attributes in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('space_id_launch',
                                                  REPO / 'launch' / 'space_id.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _launched(monkeypatch, scenario: str, mode: str, bag: str, storage: str) -> dict:
    """Node name -> the parameter overrides the launch file gives it (after nodes.yaml)."""
    module = _launch_module(monkeypatch)
    context = {'scenario': scenario, 'namespace': '/servicer', 'record': 'true',
               'bag': bag, 'storage': storage, 'mode': mode, 'realtime_priority': '',
               'use_sim_time': 'true', 'dds_profile': ''}
    nodes = [e for e in module._graph(context) if 'package' in getattr(e, 'kwargs', {})]
    params = {}
    for node in nodes:
        files, overrides = node.kwargs['parameters']
        assert files.endswith('nodes.yaml')
        assert node.kwargs['namespace'] == '/servicer'
        params[node.kwargs['name']] = overrides
    return params


def _sources_scenario(tmp_path: Path) -> Path:
    text = scenario_path('target_b').read_text()
    path = tmp_path / 'joint_effort_only.yaml'
    path.write_text(text.replace('estimator: {rows: all}', '')
                    + '\nestimator: {sources: [joint_effort]}\n')
    return path


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
@pytest.mark.parametrize('scenario', [*SCENARIOS, 'sources'])
def test_the_demo_and_the_launch_file_give_every_node_the_same_parameters(
        monkeypatch, tmp_path, scenario, mode):
    path = _sources_scenario(tmp_path) if scenario == 'sources' else scenario_path(scenario)
    bag = str(tmp_path / 'bag')
    demo = graph_parameters(path, mode, Path(bag), 'sqlite3', '/servicer')
    launched = _launched(monkeypatch, str(path), mode, bag, 'sqlite3')
    assert launched == demo
    # the graph's frames carry its namespace: the sim names them so, the others expect it
    assert demo['sim']['frame_prefix'] == 'servicer/'
    for node in ('estimator', 'contact_controller'):
        assert (demo[node]['world_frame'], demo[node]['base_frame'],
                demo[node]['target_frame']) == ('servicer/world', 'servicer/base_link',
                                                 'servicer/target')
    assert set(demo) == {'sim', 'contact_controller', 'estimator', 'bag_recorder'}
    loaded = load_scenario(path)
    # what changes a node reaches it: sources, noise, accuracy, the scenario's own file
    assert demo['estimator']['sources'] == list(loaded.estimator.sources)
    assert demo['estimator']['noise'] == loaded.noise
    assert demo['sim']['scenario'] == demo['contact_controller']['scenario'] == str(path)
    # the in-process loop's estimator is the one these parameters describe
    assert config_from(demo['estimator']) == estimator_config(loaded)
    # lockstep at normal scheduling (a realtime thread that spins starves the readers)
    priority = REALTIME_PRIORITY if mode == 'realtime' else 0
    assert demo['sim']['realtime_priority'] == priority
    assert demo['contact_controller']['realtime_priority'] == priority
    assert demo['sim']['reader_lead'] == READER_LEAD


def test_the_sources_scenario_selects_its_sources(tmp_path):
    demo = graph_parameters(_sources_scenario(tmp_path), 'lockstep', tmp_path / 'b', 'mcap')
    assert demo['estimator']['sources'] == ['joint_effort']
    # by default every source whose inputs the streams carry: both, fused
    default = graph_parameters(scenario_path('target_b'), 'lockstep', tmp_path / 'b', 'mcap')
    assert default['estimator']['sources'] == ['base_wrench', 'joint_effort']


def test_every_parameter_given_is_one_the_node_declares(tmp_path):
    from space_id_bringup.recorder_node import PARAMS as RECORDER
    from space_id_control.node import PARAMS as CONTROLLER
    from space_id_estimator.node import PARAMS as ESTIMATOR
    from space_id_sim.node import PARAMS as SIM

    declared = {'sim': SIM, 'contact_controller': CONTROLLER, 'estimator': ESTIMATOR,
                'bag_recorder': RECORDER}
    for mode in ('lockstep', 'realtime'):
        for name in SCENARIOS:
            params = graph_parameters(scenario_path(name), mode, tmp_path / 'b', 'mcap')
            for node, values in params.items():
                names = {p.name for p in declared[node]} | {'use_sim_time', 'autostart'}
                assert set(values) <= names, (node, set(values) - names)
