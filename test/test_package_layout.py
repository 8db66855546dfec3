"""Packaging checks: package.xml is sane and `colcon build` installs the ament_python layout."""

import importlib
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'space_id'
# Top-level entries of the work tree that are never part of the package sources.
NOT_SOURCES = {'.venv', 'build', 'install', 'log', '.git', 'runs'}
# Generated clutter that may appear anywhere in the tree.
CLUTTER = {'__pycache__', '.pytest_cache', '.ruff_cache', '.hypothesis', '.mypy_cache'}
COLCON_TIMEOUT_S = 300
APACHE_2_0_SHA256 = 'cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30'


def _package_xml() -> ET.Element:
    return ET.parse(REPO_ROOT / 'package.xml').getroot()


# the rosdep key of every third-party module the package imports (a new import must be added
# here and to package.xml); ROS packages are their own keys
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'pinocchio': 'pinocchio',
               'rosbags': 'python3-rosbags-pip', 'pytest': 'python3-pytest',
               'xdist': 'python3-pytest-xdist', 'hypothesis': 'python3-hypothesis',
               'mcap': 'mcap-ros2-support', 'mcap_ros2': 'mcap-ros2-support',
               'numba': 'python3-numba'}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'ament_index_python', 'launch', 'launch_ros',
                'builtin_interfaces', 'std_msgs', 'std_srvs', 'sensor_msgs', 'geometry_msgs',
                'nav_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'visualization_msgs',
                'tf2_msgs', 'lifecycle_msgs'}
# pip only, no rosdep key: ros/rosdistro at 8468e88ccd (rosdep/python.yaml) has neither dask
# nor distributed. Only the campaigns import them (space_id_experiments, benchmarks), no node:
# requirements.txt installs them, a ROS 2 install of the nodes does not need them
PIP_ONLY = {'dask', 'distributed'}
# not in the PyPI stack this repository is tested with (present on a full ROS 2 install);
# `launch` would otherwise "import" as this repository's own launch/ folder
NOT_ON_PYPI = {'launch', 'launch_ros', 'tf2_msgs'}

# Every key package.xml may name, each looked up by hand in ros/rosdistro at commit
# 8468e88ccd: the system and pip keys in rosdep/python.yaml (each with an ubuntu rule), the
# ROS keys as released packages of jazzy/distribution.yaml (each commented with its repository).
# Pinned, not fetched: a new key is checked there, then added here.
VERIFIED_ROSDEP_KEYS = frozenset({
    'python3-numpy', 'python3-scipy', 'python3-numba', 'python3-yaml', 'python3-matplotlib',
    'python3-pytest', 'python3-pytest-xdist', 'python3-hypothesis',
    'python3-rosbags-pip',  # pip: rosbags
    'mcap-ros2-support',  # pip: mcap-ros2-support, which installs mcap
    'pinocchio',  # pinocchio
    'rclpy',  # rclpy
    'rcl_interfaces', 'lifecycle_msgs', 'rosgraph_msgs', 'builtin_interfaces',  # rcl_interfaces
    'ament_index_python',  # ament_index
    'launch',  # launch
    'launch_ros',  # launch_ros
    'std_msgs', 'std_srvs', 'sensor_msgs', 'geometry_msgs', 'nav_msgs', 'diagnostic_msgs',
    'visualization_msgs',  # common_interfaces
    'tf2_msgs',  # geometry2
})


def _modules_for_dependency(key: str) -> list[str]:
    """The Python modules whose import proves the package.xml dependency `key` installed."""
    if key in ROS_PACKAGES:
        if key.endswith('_srvs'):
            return [key + '.srv']
        if key.endswith(('_msgs', '_interfaces')):
            return [key + '.msg']
        return [key]
    modules = sorted(module for module, k in ROSDEP_KEYS.items() if k == key)
    assert modules, f'{key}: in package.xml, but no module of ROSDEP_KEYS maps to it'
    return modules


def _depends(*tags: str) -> list[str]:
    return [dep.text.strip() for tag in tags for dep in _package_xml().iter(tag)]


# a <depend> is a build and an exec dependency at once
EXEC_DEPENDS = _depends('exec_depend', 'depend')
TEST_DEPENDS = _depends('test_depend')


def _third_party_imports(paths: list[Path]) -> set[str]:
    """Top-level modules imported by the files under `paths` that are neither the standard
    library nor this repository's own."""
    import ast

    own = {p.name for p in REPO_ROOT.iterdir() if p.is_dir()} | {  # packages, sibling scripts
        p.stem for folder in ('test', 'benchmarks', 'docs') for p in (REPO_ROOT / folder).glob(
            '*.py')}
    found = set()
    for root in paths:
        for path in [root] if root.is_file() else root.rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names = [node.module]
                else:
                    continue
                found |= {n.split('.')[0] for n in names}
    return {n for n in found if n not in sys.stdlib_module_names and n not in own}


def _key(module: str) -> str:
    if module in ROS_PACKAGES:
        return module
    assert module in ROSDEP_KEYS, f'{module}: imported, but has no rosdep key in this test'
    return ROSDEP_KEYS[module]


def test_every_third_party_import_has_a_package_xml_entry():
    sources = [REPO_ROOT / name for name in ('launch', 'benchmarks', 'docs')] + sorted(
        REPO_ROOT.glob('space_id_*'))
    for module in sorted(_third_party_imports(sources) - PIP_ONLY):
        assert _key(module) in EXEC_DEPENDS, f'{module}: add <exec_depend>{_key(module)}'
    for module in sorted(_third_party_imports([REPO_ROOT / 'test']) - PIP_ONLY):
        assert _key(module) in EXEC_DEPENDS + TEST_DEPENDS, \
            f'{module} (tests): add <test_depend>{_key(module)}'


def test_package_xml_manifest():
    root = _package_xml()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('version') == '0.1.0'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.find('maintainer').get('email')
    assert root.findtext('export/build_type') == 'ament_python'
    assert 'rclpy' in EXEC_DEPENDS
    assert len(EXEC_DEPENDS) == len(set(EXEC_DEPENDS)), 'duplicate exec_depend'


def test_every_package_xml_key_is_a_verified_rosdep_key():
    # every kind: depend, exec_depend, test_depend, build_depend, buildtool_depend, ...
    dependencies = [(dep.tag, dep.text.strip()) for dep in _package_xml()
                    if dep.tag.endswith('depend')]
    assert {'exec_depend', 'test_depend'} <= {tag for tag, _ in dependencies}
    unknown = [f'<{tag}>{key}' for tag, key in dependencies if key not in VERIFIED_ROSDEP_KEYS]
    assert not unknown, f'not a rosdep key checked in rosdistro: {unknown}'


def test_the_import_map_names_verified_keys_only():
    assert set(ROSDEP_KEYS.values()) | ROS_PACKAGES <= VERIFIED_ROSDEP_KEYS


def test_license_is_the_apache_2_0_text_package_xml_declares():
    import hashlib

    assert _package_xml().findtext('license') == 'Apache-2.0'
    text = (REPO_ROOT / 'LICENSE').read_bytes()
    # sha256 of https://www.apache.org/licenses/LICENSE-2.0.txt, the full text unchanged
    assert hashlib.sha256(text).hexdigest() == APACHE_2_0_SHA256


def test_resource_marker_exists():
    assert (REPO_ROOT / 'resource' / PACKAGE).is_file()


@pytest.mark.parametrize('dependency', [d for d in EXEC_DEPENDS + TEST_DEPENDS
                                        if d not in NOT_ON_PYPI])
def test_exec_depend_importable(dependency):
    for name in _modules_for_dependency(dependency):
        module = importlib.import_module(name)
        # installed, not a top-level folder of the work tree taken as a namespace package
        found = [module.__file__] if getattr(module, '__file__', None) else list(module.__path__)
        assert REPO_ROOT not in {Path(p).resolve().parent for p in found}, \
            f'{name}: not installed ({found})'
    if dependency.endswith(('_msgs', '_srvs', '_interfaces')):
        # Load the C type support too: this is what rclpy needs to publish the types.
        interfaces = [
            getattr(module, name)
            for name in dir(module)
            if not name.startswith('_') and isinstance(getattr(module, name), type)
        ]
        assert interfaces, f'{module.__name__} defines no interfaces'
        metaclass = type(interfaces[0])
        if dependency.endswith('_srvs'):
            metaclass = type(interfaces[0].Request)
        metaclass.__import_type_support__()


def _ignore_non_sources(directory: str, names: list[str]) -> set[str]:
    ignored = {n for n in names if n in CLUTTER or n.endswith('.egg-info')}
    if Path(directory).resolve() == REPO_ROOT:
        ignored |= NOT_SOURCES.intersection(names)
    return ignored


@pytest.mark.slow
def test_colcon_build_installs_ament_layout(tmp_path):
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.is_file(), f'colcon not installed next to {sys.executable} (run `make venv`)'

    source = tmp_path / 'src' / PACKAGE
    shutil.copytree(REPO_ROOT, source, ignore=_ignore_non_sources, symlinks=True)
    build, install, log = tmp_path / 'build', tmp_path / 'install', tmp_path / 'log'
    (tmp_path / 'colcon_home').mkdir()
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))  # ignore user defaults
    command = [
        str(colcon), '--log-base', str(log),
        'build',
        '--base-paths', str(source),
        '--build-base', str(build),
        '--install-base', str(install),
        '--event-handlers', 'console_cohesion+', 'desktop_notification-', 'status-',
    ]  # fmt: skip
    result = subprocess.run(
        command,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=COLCON_TIMEOUT_S,
        check=False,
    )
    output = f'$ {" ".join(command)}\n--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}'
    if result.returncode != 0:
        print(output)
        pytest.fail(f'colcon build failed with exit code {result.returncode}:\n{output}')

    prefix = install / PACKAGE
    share = prefix / 'share' / PACKAGE
    missing = []
    # what `ros2 run space_id <name>` starts on a full ROS 2 install
    for name in ('space-id', 'sim_node', 'contact_controller_node', 'estimator_node',
                 'bag_recorder_node', 'bag_player'):
        executable = prefix / 'lib' / PACKAGE / name
        if not (executable.is_file() and os.access(executable, os.X_OK)):
            missing.append(f'executable {executable}')
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    for path in (marker, share / 'package.xml', share / 'LICENSE',
                 share / 'launch' / 'space_id.launch.py',
                 share / 'launch' / 'estimator.launch.py'):
        if not path.is_file():
            missing.append(str(path))
    if not (share / 'config').is_dir():
        missing.append(f'directory {share / "config"}')
    # Every config file is installed at the same relative path (subfolders preserved).
    for path in sorted((source / 'config').rglob('*')):
        installed = share / path.relative_to(source)
        if path.is_file() and not _is_clutter(path) and not installed.is_file():
            missing.append(str(installed))
    site_packages = list(prefix.glob('lib/python3*/site-packages'))
    if len(site_packages) != 1:
        missing.append(f'{prefix}/lib/python3.*/site-packages')
    else:
        for top in ('space_id_common', 'space_id_bringup'):
            if not (site_packages[0] / top / '__init__.py').is_file():
                missing.append(str(site_packages[0] / top))
        for excluded in ('test', 'benchmarks'):
            assert not (site_packages[0] / excluded).exists(), f'{excluded}/ must not be installed'
    if missing:
        print(output)
        pytest.fail('colcon install is missing:\n  ' + '\n  '.join(missing))


def _is_clutter(path: Path) -> bool:
    return any(part in CLUTTER or part.endswith('.egg-info') for part in path.parts)


def test_rviz_config_shows_the_graph_topics():
    import yaml

    from space_id_ros import contract

    config = yaml.safe_load((REPO_ROOT / 'config' / 'space_id.rviz').read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == contract.WORLD_FRAME
    displays = {d['Class'].split('/')[-1]: d for d in manager['Displays']}
    assert {'TF', 'RobotModel', 'MarkerArray'} <= set(displays)
    topics = {d['Topic']['Value'] for d in manager['Displays'] if 'Topic' in d}
    assert topics == {'/' + contract.SIM_MARKERS, '/' + contract.ESTIMATE_MARKERS}
    assert displays['RobotModel']['Description Topic']['Value'] == '/' + \
        contract.ROBOT_DESCRIPTION
