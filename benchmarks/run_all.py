"""`make bench`: every benchmark, each printing ratios measured within its own run."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_closed_loop  # noqa: E402
import bench_estimator  # noqa: E402
import bench_graph  # noqa: E402
import bench_physics  # noqa: E402

BENCHMARKS = {
    'physics': bench_physics.main,
    'closed_loop': bench_closed_loop.main,
    'estimator': bench_estimator.main,
    'graph': bench_graph.main,
}


def main() -> int:
    results = {}
    for name, run in BENCHMARKS.items():
        print(f'== {name}', flush=True)
        results[name] = run()
    if '--json' in sys.argv:
        print(json.dumps(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
