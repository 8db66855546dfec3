"""Session-wide test configuration for space_id.

DDS isolation happens at import time, before any test module imports rclpy: every pytest
session gets its own random ROS domain and discovery limited to this host, so concurrent
test runs (or a developer's live graph) never see each other. Set SPACE_ID_KEEP_DOMAIN to
keep the caller's ROS_DOMAIN_ID.
"""

import os
from pathlib import Path

import pytest

from space_id_bringup.graph import random_domain

if not os.environ.get('SPACE_ID_KEEP_DOMAIN'):
    os.environ['ROS_DOMAIN_ID'] = str(random_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# the graph's Fast DDS profile (10 ms heartbeats), as the nodes themselves use it
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(Path(__file__).resolve().parent.parent / 'config' / 'fastdds.xml'))
os.environ.setdefault('MPLBACKEND', 'Agg')

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Absolute path of the repository root (the directory holding package.xml)."""
    return REPO_ROOT


def _module(item: pytest.Item) -> str:
    return item.nodeid.split('::')[0]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The modules with slow tests first, each module's tests kept together and in order:
    `make test` hands whole modules to its two workers (`--dist loadfile`: a module's
    fixtures, often a whole closed-loop or graph run, are made once) in this order, so that
    the short modules fill the end instead of a long one starting last."""
    slow = {_module(item) for item in items if item.get_closest_marker('slow') is not None}
    items.sort(key=lambda item: _module(item) not in slow)
