"""Lockstep node graph (sim, controller, estimator, recorder as processes over DDS) beside
the in-process closed loop on the same scenario, same run.

The graph's real-time factor is taken from simulated time over the wall time between the
first and the last /clock seen by an outside node (start-up and discovery excluded).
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

from space_id_bringup.graph import Graph, private_environment, random_domain  # noqa: E402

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


def run(duration: float = 10.0) -> dict:
    loop = run_paper_cube(duration)
    in_process = duration / loop.seconds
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
                start_nodes(graph, scenario, tmp / 'bag')
                graph.wait('sim', timeout=600)
        finally:
            side.close()
    (w0, t0), (w1, t1) = clocks[0], clocks[-1]
    return {'graph_rtf': (t1 - t0) / (w1 - w0), 'in_process_rtf': in_process,
            'target_rtf': TARGET_RTF, 'sim_seconds': duration}


def main() -> dict:
    r = run()
    verdict = 'met' if r['graph_rtf'] >= TARGET_RTF else 'MISSED'
    print(f"lockstep graph (4 processes over DDS), paper_cube {r['sim_seconds']:.0f} s: "
          f"real-time factor {r['graph_rtf']:.2f} (target >= {TARGET_RTF:.0f}: {verdict}); "
          f"in-process closed loop {r['in_process_rtf']:.2f}, ratio "
          f"{r['graph_rtf'] / r['in_process_rtf']:.2f}")
    return r


if __name__ == '__main__':
    main()
