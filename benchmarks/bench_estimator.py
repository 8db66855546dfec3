"""Estimator ingest rate and solve latency on real closed-loop measurements, same run.

Target: >= 20,000 samples/s ingest with both row sources on, and a solve <= 50 ms on this
machine (a solve of a fresh copy of the final state: a repeated solve is a cache hit). The
samples go in as the nodes, the closed loop and the offline replay feed them: one reading
per sensor message (`ingest_reading`), made before the clock starts.
"""

import tempfile
import time
from dataclasses import replace
from pathlib import Path

from loop import run_paper_cube

from space_id_bringup.closed_loop import estimator_config
from space_id_common.measurements import readings_of
from space_id_estimator.estimator import MomentumEstimator

FUSED = ('base_wrench', 'joint_effort')

TARGET_INGEST = 20_000.0
TARGET_SOLVE_MS = 50.0


def run(duration: float = 20.0) -> dict:
    loop = run_paper_cube(duration)
    measurements = loop.measurements
    loop_rate = len(measurements) / loop.seconds
    scenario = replace(loop.scenario, estimator=replace(loop.scenario.estimator,
                                                        sources=FUSED))
    estimator = MomentumEstimator(loop.robot, estimator_config(scenario))
    readings = [reading for m in measurements for reading in readings_of(m)]
    start = time.perf_counter()
    for reading in readings:
        estimator.ingest_reading(reading)
    ingest = len(measurements) / (time.perf_counter() - start)
    solves = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'state.pkl'
        estimator.save(path)
        for _ in range(5):
            fresh = MomentumEstimator.load(path, loop.robot)
            start = time.perf_counter()
            fresh.solve()
            solves.append(time.perf_counter() - start)
    return {'ingest_samples_per_s': ingest, 'solve_ms': 1e3 * min(solves),
            'closed_loop_samples_per_s': loop_rate, 'samples': len(measurements),
            'sources': list(FUSED)}


def main() -> dict:
    r = run()
    ingest_ok = 'met' if r['ingest_samples_per_s'] >= TARGET_INGEST else 'MISSED'
    solve_ok = 'met' if r['solve_ms'] <= TARGET_SOLVE_MS else 'MISSED'
    ratio = r['ingest_samples_per_s'] / r['closed_loop_samples_per_s']
    print(f"estimator ingest, both sources, {r['ingest_samples_per_s']:,.0f} samples/s (target >= "
          f"{TARGET_INGEST:,.0f}: {ingest_ok}), {ratio:.0f}x the closed loop's "
          f"{r['closed_loop_samples_per_s']:,.0f} samples/s; solve "
          f"{r['solve_ms']:.1f} ms (target <= {TARGET_SOLVE_MS:.0f} ms: {solve_ok})")
    return r


if __name__ == '__main__':
    main()
