"""Lockstep node graph (sim, controller, estimator, recorder as processes over DDS) beside
the in-process closed loop on the same scenario, same run.

The graph's real-time factor is taken from simulated time over the wall time between the
first and the last /clock seen by an outside node (start-up and discovery excluded), with
the sim and the controller at the realtime priority `space-id demo` gives them (SCHED_FIFO
`REALTIME_PRIORITY`, space_id_ros/realtime.py) and, in the same run, at normal scheduling.
Target: lockstep graph >= 3x real time at the default 5 ms control period.
"""

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from loop import run_paper_cube  # noqa: E402
from rosgraph import SideNode, short_scenario  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from space_id_bringup.graph import (  # noqa: E402
    REALTIME_PRIORITY,
    Graph,
    private_environment,
    random_domain,
)
from space_id_ros.realtime import realtime_allowed  # noqa: E402

TARGET_RTF = 3.0


def start_nodes(graph: Graph, scenario: Path, bag: Path, priority: int = 0, **sim) -> None:
    """The benchmarked graph: controller, estimator, recorder, then the sim (its extra
    parameters `sim`) once the three are there; the loop's two nodes at the realtime
    `priority` (0: normal scheduling)."""
    graph.start('contact_controller', {'scenario': str(scenario),
                                       'realtime_priority': priority})
    graph.start('estimator', {})
    graph.start('bag_recorder', {'output': str(bag)})
    graph.start('sim', {'scenario': str(scenario), 'wait_for_subscribers': 3,
                        'realtime_priority': priority, **sim})
    graph.expected_exit.add('sim')


def graph_rtf(duration: float, priority: int) -> float:
    """The lockstep graph's real-time factor on `duration` s of the paper cube, the loop's
    two nodes at `priority` (0: normal scheduling)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenario = short_scenario(tmp, duration)
        domain = random_domain()
        side = SideNode('bench_clock', domain)
        clocks = []
        side.node.create_subscription(
            Clock, '/clock', lambda m: clocks.append((time.monotonic(), m.clock.sec
                                                      + m.clock.nanosec * 1e-9)), 100)
        try:
            with Graph(private_environment(domain), tmp / 'logs') as graph:
                start_nodes(graph, scenario, tmp / 'bag', priority)
                graph.wait('sim', timeout=600)
        finally:
            side.close()
    (w0, t0), (w1, t1) = clocks[0], clocks[-1]
    return (t1 - t0) / (w1 - w0)


def run(duration: float = 10.0) -> dict:
    loop = run_paper_cube(duration)
    return {'graph_rtf': graph_rtf(duration, REALTIME_PRIORITY),
            'graph_rtf_normal': graph_rtf(duration, 0),
            'priority': REALTIME_PRIORITY if realtime_allowed(REALTIME_PRIORITY) else 0,
            'in_process_rtf': duration / loop.seconds, 'target_rtf': TARGET_RTF,
            'sim_seconds': duration}


def main() -> dict:
    r = run()
    verdict = 'met' if r['graph_rtf'] >= TARGET_RTF else 'MISSED'
    loop = f"SCHED_FIFO {r['priority']}" if r['priority'] else 'normal scheduling (refused)'
    print(f"lockstep graph (4 processes over DDS), paper_cube {r['sim_seconds']:.0f} s: "
          f"real-time factor {r['graph_rtf']:.2f} with the loop at {loop} (target >= "
          f"{TARGET_RTF:.0f}: {verdict}), {r['graph_rtf_normal']:.2f} at normal scheduling; "
          f"in-process closed loop {r['in_process_rtf']:.2f}, ratio "
          f"{r['graph_rtf'] / r['in_process_rtf']:.2f}")
    return r


if __name__ == '__main__':
    main()
