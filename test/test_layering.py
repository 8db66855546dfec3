"""The layering of docs/design.md, checked on the tree and on the interpreter: space_id_common
and the lockstep stepper are ROS-free, the three node packages never import each other and
their cores never import rclpy, and the offline path runs with rclpy unimportable."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosgraph import short_scenario
from streams import write_measurement_bag

from space_id_bringup.offline import estimate_bag

ROOT = Path(__file__).resolve().parent.parent
NODE_PACKAGES = ('space_id_sim', 'space_id_control', 'space_id_estimator')
ROS_IMPORT = re.compile(r'^\s*(from|import)\s+(rclpy|[a-z_]+_msgs)\b', re.MULTILINE)
# rclpy made unimportable, as on a machine without ROS: `import rclpy` raises ImportError
BLOCK_RCLPY = "import sys; sys.modules['rclpy'] = None; "


def _modules(package: str, skip: tuple[str, ...] = ()) -> list[str]:
    folder = ROOT.joinpath(*package.split('.'))
    return [f'{package}.{p.stem}' for p in sorted(folder.glob('*.py'))
            if p.stem != '__init__' and p.stem not in skip]


PURE_MODULES = (
    _modules('space_id_common')
    + [m for package in NODE_PACKAGES for m in _modules(package, skip=('node',))]
    + _modules('space_id_bringup.bags')
    + ['space_id_ros.contract', 'space_id_ros.conversions', 'space_id_ros.assembly',
       'space_id_ros.diagnostics', 'space_id_bringup.offline',
       'space_id_bringup.closed_loop', 'space_id_bringup.cli']
    + _modules('space_id_experiments')
)


def test_no_ros_import_in_the_common_package_nor_in_the_stepper():
    files = sorted((ROOT / 'space_id_common').glob('*.py')) + [
        ROOT / 'space_id_sim' / 'lockstep.py']
    offenders = [str(f.relative_to(ROOT)) for f in files if ROS_IMPORT.search(f.read_text())]
    assert offenders == []


def test_the_node_packages_never_import_each_other_and_their_cores_not_rclpy():
    offenders = []
    for package in NODE_PACKAGES:
        for path in sorted((ROOT / package).glob('*.py')):
            text = path.read_text()
            for other in NODE_PACKAGES:
                if other != package and re.search(rf'^\s*(from|import)\s+{other}\b', text,
                                                  re.MULTILINE):
                    offenders.append(f'{path.relative_to(ROOT)} imports {other}')
            if path.stem != 'node' and re.search(r'^\s*(from|import)\s+(rclpy|space_id_ros)\b',
                                                 text, re.MULTILINE):
                offenders.append(f'{path.relative_to(ROOT)} imports ROS glue')
    assert offenders == []


def test_every_pure_module_imports_with_rclpy_unimportable():
    code = BLOCK_RCLPY + 'import importlib\n' + ''.join(
        f'importlib.import_module({name!r})\n' for name in PURE_MODULES) + \
        "assert sys.modules['rclpy'] is None, 'rclpy was imported'\nprint('imported')"
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)
    assert result.returncode == 0 and 'imported' in result.stdout, result.stderr[-2000:]


@pytest.mark.slow
def test_the_offline_estimate_of_a_bag_runs_with_rclpy_unimportable(tmp_path):
    scenario = short_scenario(tmp_path, 4.0)
    bag = tmp_path / 'bag'
    write_measurement_bag(bag, scenario)
    code = BLOCK_RCLPY + ('from space_id_bringup.cli import main; '
                          f"raise SystemExit(main(['estimate', {str(bag)!r}, '--json']))")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)
    here = estimate_bag(bag)
    assert report['samples'] == here.samples == 800
    np.testing.assert_array_equal(report['estimate']['theta'], here.estimate.theta)


def test_the_benchmarks_import():
    """`make bench` and docs/tables.py run them: a rename elsewhere must not break them."""
    code = ('import sys; sys.path.insert(0, "benchmarks"); '
            'import run_all, accuracy; print(sorted(run_all.BENCHMARKS))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-2000:]
