"""Broken Fast DDS shared-memory ports (an empty port file a killed process left) are found
by domain and cleared before a private graph joins that domain, so its nodes come up."""

import os
import subprocess
import sys
import time

import pytest

from space_id_bringup.graph import private_environment, random_domain
from space_id_ros.shared_memory import (
    SETTLE_S,
    SHM_DIR,
    broken_ports,
    clear_broken_ports,
    domain_ports,
)


def _port_file(root, port: int, size: int = 0, age: float = 3600.0):
    path = root / f'fastrtps_port{port}'
    path.write_bytes(b'\0' * size)
    stamp = time.time() - age
    os.utime(path, (stamp, stamp))
    return path


def test_only_the_empty_settled_port_files_of_the_domain_are_broken(tmp_path):
    first = domain_ports(7)[0]
    assert first == 7400 + 250 * 7 and len(domain_ports(7)) == 250
    broken = _port_file(tmp_path, first + 13)
    _port_file(tmp_path, first + 11, size=64)  # a live or intact port
    _port_file(tmp_path, first + 15, age=SETTLE_S / 2)  # its creator may be sizing it
    _port_file(tmp_path, domain_ports(8)[0] + 13)  # another domain's
    (tmp_path / f'fastrtps_port{first + 13}_el').write_bytes(b'')  # a lock, not a port
    assert broken_ports(7, tmp_path) == [broken]
    assert clear_broken_ports(7, tmp_path) == [broken]
    assert not broken.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([
        f'fastrtps_port{first + 11}', f'fastrtps_port{first + 15}',
        f'fastrtps_port{domain_ports(8)[0] + 13}', f'fastrtps_port{first + 13}_el'])


@pytest.mark.ros
@pytest.mark.skipif(not SHM_DIR.is_dir(), reason='no /dev/shm on this host')
def test_a_participant_comes_up_in_a_domain_a_killed_process_left_broken():
    """The first participant's own ports planted empty: without the clearing, rclpy.init
    hangs there for good (measured), and the child is killed at the timeout."""
    domain = random_domain()
    first = domain_ports(domain)[0]
    planted = [_port_file(SHM_DIR, first + offset) for offset in (10, 11)]
    try:
        env = private_environment(domain)
        assert not any(p.exists() for p in planted)
        child = subprocess.run(
            [sys.executable, '-c', 'import rclpy; rclpy.init(); '
             'rclpy.create_node("probe"); print("up")'],
            env=env, capture_output=True, text=True, timeout=60)
        assert child.stdout.strip() == 'up', child.stderr[-500:]
    finally:
        for path in planted:
            path.unlink(missing_ok=True)
