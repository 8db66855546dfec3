"""A campaign on 2 workers against 1: the speed-up of the same runs on a LocalCluster.

Target: >= 1.8 with 2 workers (on a machine with 2 free cores). Each cluster is started and
each of its workers has imported the experiments and made one short run before the clock
starts (what a campaign of many runs pays once per worker: the first run in a process takes
about 1.7 s more than the next, its models loaded and its caches filled); the runs are 8
short calibration runs of target A, each written to its file as in any campaign. The two
clusters take turns over ROUNDS rounds and each keeps its fastest round: on a shared
machine another tenant's burst slows one round, and taking turns keeps a slow stretch from
landing on one side only.
"""

import importlib
import tempfile
import time
from pathlib import Path

from space_id_common.threads import one_blas_thread
from space_id_experiments.campaign import Campaign
from space_id_experiments.identification import _run_all, case_run

TARGET_SPEEDUP = 1.8
RUNS = 8
DURATION = 8.0  # simulated s per run
ROUNDS = 4
WARM_DURATION = 1.0  # simulated s of each worker's first run, before the clock


def _cases() -> list[dict]:
    return [{'target': 'target_a', 'noise': 'nominal', 'seed': seed, 'duration': DURATION,
             'source_sets': ['fused']} for seed in range(1, RUNS + 1)]


def _timed(workers: int, folder: Path) -> float:
    """Wall seconds of the runs on a warm LocalCluster of `workers` processes."""
    from distributed import Client, LocalCluster

    one_blas_thread()  # as a campaign's own LocalCluster: its workers inherit it
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=':0') as cluster, Client(cluster) as client:
        client.run(importlib.import_module, 'space_id_experiments.identification')
        client.run(case_run, **{**_cases()[0], 'seed': 0, 'duration': WARM_DURATION})
        campaign = Campaign('bench', folder, scheduler=cluster.scheduler_address,
                            progress=False)
        start = time.perf_counter()
        _, failed = _run_all(campaign, _cases())
        wall = time.perf_counter() - start
    assert not failed, failed
    return wall


def run(rounds: int = ROUNDS) -> dict:
    walls: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for turn in range(rounds):
            for workers in (1, 2):
                # a fresh folder each time: no run is skipped as already done
                walls[workers].append(_timed(workers, Path(tmp) / f'{workers}_{turn}'))
    one, two = min(walls[1]), min(walls[2])
    return {'speedup_2_workers': one / two, 'wall_1_worker_s': one, 'wall_2_workers_s': two,
            'rounds_1_worker_s': walls[1], 'rounds_2_workers_s': walls[2], 'runs': RUNS,
            'duration_s': DURATION, 'rounds': rounds, 'target_speedup': TARGET_SPEEDUP}


def main() -> dict:
    r = run()
    ok = 'met' if r['speedup_2_workers'] >= TARGET_SPEEDUP else 'MISSED'
    print(f"campaign of {r['runs']} runs: 2 workers {r['speedup_2_workers']:.2f}x faster than "
          f"1 (target >= {TARGET_SPEEDUP}: {ok}); fastest of {r['rounds']} rounds each, "
          f"{r['wall_1_worker_s']:.1f} s against {r['wall_2_workers_s']:.1f} s")
    return r


if __name__ == '__main__':
    main()
