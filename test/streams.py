"""Measurement streams of the in-process closed loop, for tests that replay them."""

from space_id_bringup.closed_loop import LoopResult, run_closed_loop


class _Recorder:
    """Takes the estimator's place in the loop and keeps every measurement."""

    def __init__(self) -> None:
        self.samples = []

    def ingest(self, m, in_contact) -> None:
        self.samples.append((m, in_contact))

    def solve(self) -> None:
        return None


def record_measurements(scenario, robot) -> tuple[list, LoopResult]:
    """((measurement, in_contact) for every step, the loop's result) of one run."""
    recorder = _Recorder()
    result = run_closed_loop(scenario, robot, estimator=recorder, progress=False)
    return recorder.samples, result
