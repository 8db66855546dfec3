"""The live motion-model estimator on a pose-only stream: simulated seconds per wall second.

Target: >= 5x real time with both row sources (fused), the estimator taking every reading of
a 60 s `pose_only` run of target A through the session the node runs (a solve at each
published estimate, every second of navigation; the window sliding). The readings are
recorded from the in-process loop before the clock starts.
"""

import time
from types import SimpleNamespace

from space_id_bringup.closed_loop import run_closed_loop
from space_id_common.paths import config_dir
from space_id_common.robot import load_robot_model
from space_id_common.scenario import ROW_SOURCES, load_scenario, with_overrides
from space_id_common.timebase import to_ns
from space_id_estimator.session import DEFAULTS, EstimationSession, estimator_config, estimator_of

TARGET_RTF = 5.0


class _Recorder:
    """The estimator's place in the loop: keeps every reading in merge order."""

    def __init__(self, navigation: str) -> None:
        self.readings: list = []
        self.config = SimpleNamespace(sources=ROW_SOURCES, navigation=navigation)

    def ingest_reading(self, reading, in_contact) -> None:
        self.readings.append((reading, in_contact))

    def solve(self) -> None:
        return None


def run(duration: float = 60.0) -> dict:
    scenario = with_overrides(load_scenario(config_dir() / 'scenarios/target_a.yaml'),
                              duration=duration, sensors='pose_only')
    robot = load_robot_model()
    recorder = _Recorder(scenario.navigation)
    run_closed_loop(scenario, robot, estimator=recorder, progress=False)
    readings = recorder.readings
    stream = readings[-1][0].stamp - readings[0][0].stamp
    estimator = estimator_of(robot, estimator_config(scenario))
    session = EstimationSession(estimator, to_ns(DEFAULTS['publish_period']))
    start = time.perf_counter()
    reports = 0
    for reading, in_contact in readings:
        reports += len(session.add(reading, in_contact))
    wall = time.perf_counter() - start
    return {'pose_only_rtf': stream / wall, 'stream_s': stream, 'wall_s': wall,
            'estimates': reports, 'model': estimator.config.model,
            'sources': list(estimator.config.sources),
            'marginalised': estimator.marginalised, 'target_rtf': TARGET_RTF}


def main() -> dict:
    r = run()
    ok = 'met' if r['pose_only_rtf'] >= TARGET_RTF else 'MISSED'
    print(f"motion-model estimator on a pose-only stream, both sources: "
          f"{r['pose_only_rtf']:.1f}x real time (target >= {TARGET_RTF:.0f}x: {ok}); "
          f"{r['stream_s']:.0f} s of stream in {r['wall_s']:.1f} s, {r['estimates']} "
          f"estimates, {r['marginalised']} samples marginalised")
    return r


if __name__ == '__main__':
    main()
