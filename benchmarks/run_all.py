"""`make bench`: every benchmark, each printing ratios measured within its own run."""

import contextlib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_campaign  # noqa: E402
import bench_closed_loop  # noqa: E402
import bench_dds  # noqa: E402
import bench_estimator  # noqa: E402
import bench_graph  # noqa: E402
import bench_physics  # noqa: E402
import bench_pose_only  # noqa: E402
import bench_realtime  # noqa: E402

BENCHMARKS = {
    'physics': bench_physics.main,
    'closed_loop': bench_closed_loop.main,
    'estimator': bench_estimator.main,
    'pose_only': bench_pose_only.main,
    'graph': bench_graph.main,
    'realtime': bench_realtime.main,
    'dds': bench_dds.main,
    'campaign': bench_campaign.main,
}


def summary(results: dict) -> dict:
    """The headline figure of each benchmark with its target (every figure a ratio or rate
    measured within this run), and each benchmark's own details."""
    physics, loop = results['physics'], results['closed_loop']
    estimator, graph, dds = results['estimator'], results['graph'], results['dds']
    return {
        'physics': {'ratio': physics['ratio'], 'target': physics['target_ratio']},
        'closed_loop': {'real_time_factor': loop['closed_loop_rtf'],
                        'target': loop['target_rtf']},
        'graph': {'real_time_factor': graph['graph_rtf'], 'target': graph['target_rtf'],
                  'priority': graph['priority'],
                  'real_time_factor_at_priority': graph['graph_rtf_priority']},
        'estimator': {'samples_per_s': estimator['ingest_samples_per_s'],
                      'solve_ms': estimator['solve_ms'],
                      # the live motion model on a pose-only stream, both row sources
                      'pose_only_rtf': results['pose_only']['pose_only_rtf'],
                      'pose_only_target': results['pose_only']['target_rtf']},
        'realtime': {'busy_share': results['realtime']['busy_share'],
                     'target': results['realtime']['target_busy'],
                     'deadline_misses': results['realtime']['deadline_misses'],
                     'sim_over_wall': results['realtime']['sim_over_wall'],
                     'round_trip_ms': results['realtime']['round_trip_ms'],
                     'scheduling': results['realtime']['scheduling'],
                     'control_period_ms': results['realtime']['control_period_ms']},
        # what the middleware alone takes here (bench_dds), and with it the floors under the
        # graph's figures: the realtime sim's busy share cannot fall below its publishes
        # plus its own in-process work; the lockstep graph cannot run faster than its
        # step's publishes, one after another, plus the in-process loop's work
        'dds': {'cpu_us_per_message': dds['cpu_us_per_message'],
                'realtime_sim_busy_floor': dds['realtime_sim_busy_floor']
                + 1.0 / loop['sim_only_rtf'],
                'graph_rtf_ceiling': 1.0 / (1.0 / dds['graph_rtf_ceiling']
                                            + 1.0 / loop['closed_loop_rtf'])},
        # the same runs of a campaign on a 2-worker LocalCluster against 1 worker
        'campaign': {'speedup_2_workers': results['campaign']['speedup_2_workers'],
                     'target': results['campaign']['target_speedup']},
        'details': results,
    }


def main() -> int:
    as_json = '--json' in sys.argv
    results = {}
    # with --json, stdout carries the one JSON object; the progress lines go to stderr
    with contextlib.redirect_stdout(sys.stderr if as_json else sys.stdout):
        for name, run in BENCHMARKS.items():
            print(f'== {name}', flush=True)
            results[name] = run()
    if as_json:
        print(json.dumps(summary(results)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
