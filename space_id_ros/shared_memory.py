"""Fast DDS shared-memory ports a killed process left broken, which hang a new participant.

Fast DDS gives every participant on a host a shared-memory port per locator, a file
`/dev/shm/fastrtps_port<N>` named by the port number of the RTPS port formula (7400 + 250 x
domain + offset). A process killed between creating that file and sizing it leaves it empty,
and the next participant of that domain to be given that port number hangs in `rclpy.init`
for good (measured: a graph's second node never came up, its log empty). Such a file holds
nothing, so removing it is safe once no creator can still be sizing it.
"""

import sys
import time
from pathlib import Path

SHM_DIR = Path('/dev/shm')
PORT_BASE, DOMAIN_GAIN = 7400, 250  # RTPS port formula, PB and DG (DDSI-RTPS 9.6.1.1)
SETTLE_S = 10.0  # an empty port file older than this has no live creator


def domain_ports(domain: int) -> range:
    """The port numbers of one domain's participants (every offset of the formula)."""
    first = PORT_BASE + DOMAIN_GAIN * domain
    return range(first, first + DOMAIN_GAIN)


def broken_ports(domain: int, root: Path = SHM_DIR, now: float | None = None) -> list[Path]:
    """The empty, settled shared-memory port files of `domain`'s ports under `root`."""
    now = time.time() if now is None else now
    ports = domain_ports(domain)
    found = []
    for path in root.glob('fastrtps_port*'):
        number = path.name.removeprefix('fastrtps_port')
        if not number.isdigit() or int(number) not in ports:
            continue
        try:
            info = path.stat()
        except OSError:  # removed meanwhile
            continue
        if info.st_size == 0 and now - info.st_mtime > SETTLE_S:
            found.append(path)
    return sorted(found)


def clear_broken_ports(domain: int, root: Path = SHM_DIR) -> list[Path]:
    """Remove `domain`'s broken port files (their semaphores Fast DDS recreates itself),
    saying so on stderr; the files removed."""
    removed = []
    for path in broken_ports(domain, root):
        try:
            path.unlink()
        except OSError:
            continue
        removed.append(path)
        print(f'space-id: removed {path}, an empty Fast DDS shared-memory port a killed '
              f'process left in ROS domain {domain} (it hangs the next participant given '
              'that port)', file=sys.stderr, flush=True)
    return removed
