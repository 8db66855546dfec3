"""A campaign on 2 workers against 1: the speed-up of the same runs on a LocalCluster.

Target: >= 1.8 with 2 workers (on a machine with 2 free cores). Each cluster is started and
its workers have imported the experiments before the clock starts (what a campaign of many
runs pays once); the runs are 6 short calibration runs of target A, each written to its
file as in any campaign.
"""

import importlib
import tempfile
import time
from pathlib import Path

from space_id_experiments.campaign import Campaign
from space_id_experiments.identification import _run_all

TARGET_SPEEDUP = 1.8
RUNS = 6
DURATION = 8.0  # simulated s per run


def _cases() -> list[dict]:
    return [{'target': 'target_a', 'noise': 'nominal', 'seed': seed, 'duration': DURATION,
             'source_sets': ['fused']} for seed in range(1, RUNS + 1)]


def _timed(workers: int, folder: Path) -> float:
    """Wall seconds of the runs on a warm LocalCluster of `workers` processes."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=':0') as cluster, Client(cluster) as client:
        client.run(importlib.import_module, 'space_id_experiments.identification')
        campaign = Campaign('bench', folder, scheduler=cluster.scheduler_address,
                            progress=False)
        start = time.perf_counter()
        _, failed = _run_all(campaign, _cases())
        wall = time.perf_counter() - start
    assert not failed, failed
    return wall


def run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        one = _timed(1, Path(tmp) / 'one')
        two = _timed(2, Path(tmp) / 'two')
    return {'speedup_2_workers': one / two, 'wall_1_worker_s': one, 'wall_2_workers_s': two,
            'runs': RUNS, 'duration_s': DURATION, 'target_speedup': TARGET_SPEEDUP}


def main() -> dict:
    r = run()
    ok = 'met' if r['speedup_2_workers'] >= TARGET_SPEEDUP else 'MISSED'
    print(f"campaign of {r['runs']} runs: 2 workers {r['speedup_2_workers']:.2f}x faster than "
          f"1 (target >= {TARGET_SPEEDUP}: {ok}); {r['wall_1_worker_s']:.1f} s against "
          f"{r['wall_2_workers_s']:.1f} s")
    return r


if __name__ == '__main__':
    main()
