"""A probe of the host's own stalls, beside a realtime run: one process per CPU, pinned to it,
at a realtime priority above the loop's, waking every millisecond and noting each wake-up
that came late (as `cyclictest` does).

A realtime run's deadline misses mean something only against what the host allowed: the
loop answers in about a third of its period, so a miss needs the host to take milliseconds
from it. A probe pinned to a CPU that the host took away (another tenant, the hypervisor)
wakes late by as long, so a stall shows in the probe of that CPU at the time it happened (a
stall may come as many small bites: they are added up). A miss with no stall before it came
from something the probe does not see: the code, or a host that slowed the CPU without
stopping it (docs/graph.md measures both).

Run as a script it is the probe itself: `python stalls.py CPU`, until its stdin closes; it
prints one JSON object.
"""

import gc
import json
import os
import select
import subprocess
import sys
import time
from dataclasses import dataclass

PRIORITY = 60  # SCHED_FIFO, above the loop's (space_id_bringup.graph.REALTIME_PRIORITY)
TICK = 1e-3  # s between wake-ups
STALL = 0.25e-3  # s: a wake-up later than this is a stall (the host's bites add up)


@dataclass(frozen=True)
class Stall:
    cpu: int
    at: float  # time.monotonic() the wake-up was due
    late: float  # s


class StallProbe:
    """The probes of every CPU this process may run on, from `start` to `stop`: their
    stalls, and whether each got its realtime priority."""

    def __init__(self) -> None:
        self.cpus = sorted(os.sched_getaffinity(0))
        self.procs: list[subprocess.Popen] = []
        self.stalls: list[Stall] = []
        self.fifo: bool | None = None

    def start(self) -> 'StallProbe':
        self.procs = [subprocess.Popen([sys.executable, __file__, str(cpu)],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                      for cpu in self.cpus]
        return self

    def stop(self) -> None:
        reports = []
        for proc in self.procs:
            out, _ = proc.communicate(input='', timeout=30)
            reports.append(json.loads(out))
        self.procs = []
        self.fifo = all(r['fifo'] for r in reports)
        self.stalls = sorted((Stall(r['cpu'], at, late) for r in reports
                              for at, late in r['stalls']), key=lambda s: s.at)

    def stall_time(self, start: float, end: float) -> float:
        """How long the host held the probes back between `start` and `end`, s (both CPUs'
        stalls added)."""
        return sum(s.late for s in self.stalls if start <= s.at <= end)

    def explains(self, miss: float, period: float) -> bool:
        """Whether the host stalled enough to make the deadline miss seen at `miss`: at
        least half a period (the loop's answer normally takes less than half its period)
        within the three periods before (the step's own and the two it may have come late
        by)."""
        return self.stall_time(miss - 3 * period, miss) >= period / 2

    def unexplained(self, misses: list[float], period: float) -> list[float]:
        """The misses (times seen) that no stall of the host explains."""
        return [t for t in misses if not self.explains(t, period)]


def _probe(cpu: int) -> dict:
    """Wake every TICK on `cpu` until stdin closes; the wake-ups later than STALL."""
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY))
        fifo = True
    except PermissionError:
        fifo = False
    gc.disable()  # its own pauses are not the host's
    stalls, wakeups = [], 0
    due = time.monotonic() + TICK
    while True:
        ready, _, _ = select.select([sys.stdin], [], [], max(0.0, due - time.monotonic()))
        if ready:  # closed: the run is over
            break
        now = time.monotonic()
        wakeups += 1
        if now - due > STALL:
            stalls.append((due, now - due))
        due += TICK
        if due < now:  # the ticks a stall swallowed are not stalls of their own
            due = now + TICK
    return {'cpu': cpu, 'fifo': fifo, 'wakeups': wakeups, 'stalls': stalls}


if __name__ == '__main__':
    print(json.dumps(_probe(int(sys.argv[1]))))
