"""Session-wide test configuration for space_id.

DDS isolation happens at import time, before any test module imports rclpy: every pytest
session gets its own random ROS domain and discovery limited to this host, so concurrent
test runs (or a developer's live graph) never see each other, and each xdist worker draws
its private graphs' domains from a range of its own. Set SPACE_ID_KEEP_DOMAIN to keep the
caller's ROS_DOMAIN_ID.
"""

import os
from pathlib import Path

import pytest

from space_id_bringup.graph import DOMAINS, DOMAINS_VARIABLE, random_domain


def _worker_domains() -> str | None:
    """Worker k of n (pytest-xdist) draws its domains from the k-th of n disjoint ranges:
    with one shared range, two workers' private graphs met by chance (one worker's test read
    the other's estimator diagnostics)."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    if not worker.startswith('gw') or count < 2:
        return None
    width = (DOMAINS[1] - DOMAINS[0] + 1) // count
    # (modulo: a worker xdist starts in place of a crashed one is numbered on, gw2 of 2)
    lo = DOMAINS[0] + int(worker[2:]) % count * width
    return f'{lo}-{lo + width - 1}'


if (domains := _worker_domains()) is not None:
    os.environ[DOMAINS_VARIABLE] = domains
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
