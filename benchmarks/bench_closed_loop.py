"""Closed-loop real-time factor (sim + controller) beside the sim-only rate, same run.

The sim-only pass replays the closed loop's own command sequence open loop, so both passes
integrate the same contact history and the difference is the controller's cost. Both run
with the heap they start with frozen, as `run_closed_loop` runs (space_id_common.heap).
Target: closed-loop real-time factor >= 20 on this 2-core machine.
"""

import time

from loop import run_paper_cube

from space_id_common.heap import frozen_heap
from space_id_sim.simulator import Simulator

TARGET_RTF = 20.0


def run(duration: float = 10.0) -> dict:
    loop = run_paper_cube(duration)
    replay = Simulator(loop.scenario, loop.robot)
    with frozen_heap():  # as the loop's
        start = time.perf_counter()
        for command in loop.commands:
            replay.measure()
            replay.apply(command)
            replay.advance()
        open_loop = time.perf_counter() - start
    return {
        'closed_loop_rtf': duration / loop.seconds,
        'sim_only_rtf': duration / open_loop,
        'controller_share': 1.0 - open_loop / loop.seconds,
        'target_rtf': TARGET_RTF,
        'sim_seconds': duration,
    }


def main() -> dict:
    r = run()
    verdict = 'met' if r['closed_loop_rtf'] >= TARGET_RTF else 'MISSED'
    print(f"closed loop (sim + controller), paper_cube {r['sim_seconds']:.0f} s: real-time "
          f"factor {r['closed_loop_rtf']:.2f}; sim only (same commands): "
          f"{r['sim_only_rtf']:.2f}; controller share of the loop "
          f"{100 * r['controller_share']:.0f} % (target >= {TARGET_RTF:.0f}: {verdict})")
    return r


if __name__ == '__main__':
    main()
