"""How much of an estimate's error the relative navigation's noise makes, and whether the
reported covariance covers it.

One closed-loop run of a target is recorded with the noise-free readings beside the noisy
ones; the recorded streams are then replayed into the estimator with every robot stream
noise-free and the navigation drawn afresh `draws` times: with every channel of its noise
and with each channel alone (position, attitude, linear and angular velocity). On the same
true trajectory, only the navigation noise differs between draws, so per published
parameter the spread of the estimates over the draws is the navigation's share of the
error; against the reported sigma (which still counts the robot's noise, left out here:
it can only be too large) a spread above 1 means the covariance does not cover it.
"""

from dataclasses import replace

import numpy as np

from space_id_bringup.progress import Progress
from space_id_common.measurements import TargetTruth
from space_id_common.parameters import LABELS
from space_id_common.paths import scenario_path
from space_id_common.scenario import load_scenario, with_overrides

SOURCES = ('base_wrench', 'joint_effort')
# channel -> the slices of the 12 navigation noise components it draws
# (position, attitude in the target frame, linear and angular body twist)
CHANNELS = {'all': slice(0, 12), 'position': slice(0, 3), 'attitude': slice(3, 6),
            'linear_velocity': slice(6, 9), 'angular_velocity': slice(9, 12)}


class _Recorder:
    """In the closed loop's estimator (or bound) place: keeps every reading it is fed, in
    merge order, and passes it on to `inner` if there is one."""

    def __init__(self, inner=None) -> None:
        self.inner, self.readings = inner, []

    def ingest_reading(self, reading, in_contact: bool = True) -> None:
        self.readings.append((reading, in_contact))
        if self.inner is not None:
            self.inner.ingest_reading(reading, in_contact)

    def solve(self):
        return self.inner.solve()


def record(target: str, seed: int, duration: float | None, sensors: str | None) -> dict:
    """One closed-loop run (its estimator fed the noisy readings, so that a release on
    identification falls where it would): the noise-free readings in the order the
    estimator took them, with what a replay needs."""
    from space_id_bringup.closed_loop import run_closed_loop
    from space_id_common.robot import load_robot_model
    from space_id_estimator.estimator import MomentumEstimator
    from space_id_estimator.session import estimator_config

    scenario = with_overrides(load_scenario(scenario_path(target)), noise='nominal',
                              seed=seed, duration=duration, sensors=sensors)
    scenario = replace(scenario, estimator=replace(scenario.estimator, sources=SOURCES))
    robot, truth = load_robot_model(), TargetTruth.of(scenario.target)
    config = estimator_config(scenario)
    noisy = _Recorder(MomentumEstimator(robot, config))
    clean = _Recorder()  # in the bound's place: the loop hands it the noise-free readings
    result = run_closed_loop(scenario, robot, estimator=noisy, bound=clean, progress=False)
    pairs = list(zip(noisy.readings, clean.readings, strict=True))
    if any((a.sensor, a.stamp) != (b.sensor, b.stamp) for (a, _), (b, _) in pairs):
        raise RuntimeError('the noisy and noise-free streams were merged differently')
    return {'robot': robot, 'truth': truth, 'config': config,
            'clean': [(b, flag) for _, (b, flag) in pairs], 'ending': result.ending}


def perturbed(reading, sigma: np.ndarray, draw: np.ndarray):
    """A noise-free navigation reading with the noise `sigma * draw` (12 components),
    reporting `sigma` as its own."""
    from space_id_sim.sensors import perturb_attitude

    v = dict(reading.values)
    e = sigma * draw
    v['target_position'] = np.asarray(v['target_position'], float) + e[:3]
    v['target_orientation'] = perturb_attitude(np.asarray(v['target_orientation'], float),
                                               e[3:6])
    v['target_twist'] = np.asarray(v['target_twist'], float) + e[6:]
    v['target_pose_sigma'], v['target_twist_sigma'] = sigma[:6].copy(), sigma[6:].copy()
    return replace(reading, values=v)


def replay(recorded: dict, channel: str | None, rng: np.random.Generator):
    """The estimate from the recorded run with noise-free robot streams and the navigation
    noise of `channel` drawn from `rng`, the other channels noise-free and reported so
    (None: every channel noise-free)."""
    from space_id_estimator.estimator import MomentumEstimator

    estimator = MomentumEstimator(recorded['robot'], recorded['config'])
    drawn = np.zeros(12, bool)
    if channel is not None:
        drawn[CHANNELS[channel]] = True
    for reading, in_contact in recorded['clean']:
        if reading.sensor == 'target_odom':
            v = reading.values
            sigma = np.concatenate([v['target_pose_sigma'], v['target_twist_sigma']])
            draw = rng.standard_normal(12) if channel is not None else np.zeros(12)
            reading = perturbed(reading, np.where(drawn, sigma, 0.0), draw)
        estimator.ingest_reading(reading, in_contact)
    return estimator.solve()


def statistics(estimates: np.ndarray, stds: np.ndarray, truth: np.ndarray) -> dict:
    """Per parameter over the draws: mean z, RMS z, and the spread of the estimates over
    the RMS reported sigma."""
    z = (estimates - truth) / stds
    spread = np.std(estimates, axis=0, ddof=1) / np.sqrt(np.mean(stds**2, axis=0))
    return {'mean_z': z.mean(axis=0).tolist(), 'rms_z': np.sqrt((z**2).mean(axis=0)).tolist(),
            'spread_over_sigma': spread.tolist()}


def run_navigation(target: str = 'target_a', seed: int = 1, draws: int = 16,
                   duration: float | None = None, sensors: str | None = 'realistic',
                   progress: bool = True) -> dict:
    """The study of the module docstring: one recorded run, `draws` navigation draws per
    channel (the same draws' generator seed for every channel)."""
    recorded = record(target, seed, duration, sensors)
    truth = recorded['truth'].parameters
    noise_free = replay(recorded, None, np.random.default_rng(0))
    channels = {}
    bar = Progress(draws * len(CHANNELS), f'navigation {target}', unit='replays') \
        if progress else None
    for k, channel in enumerate(CHANNELS):
        rng = np.random.default_rng(seed)
        estimates, stds = [], []
        for i in range(draws):
            estimate = replay(recorded, channel, rng)
            estimates.append(estimate.parameters)
            stds.append(estimate.parameters_std)
            if bar:
                bar.update(k * draws + i + 1)
        channels[channel] = statistics(np.array(estimates), np.array(stds), truth)
    if bar:
        bar.close()
    return {'target': target, 'seed': seed, 'draws': draws,
            'sensors': sensors or 'scenario', 'ending': recorded['ending'],
            'labels': list(LABELS),
            'noise_free_error': (noise_free.parameters - truth).tolist(),
            'channels': channels}


def format_navigation(report: dict) -> str:
    """The study as a table: per channel, the spread over the reported sigma and RMS z of
    each parameter."""
    labels = report['labels']
    lines = [f"navigation noise on one run: {report['target']}, seed {report['seed']}, "
             f"sensors {report['sensors']}, {report['draws']} draws per channel "
             '(robot streams noise-free)',
             f"{'channel':18s} {'':6s} " + ' '.join(f'{label:>8s}' for label in labels)]
    for channel, stats in report['channels'].items():
        for key, name in (('spread_over_sigma', 'spread'), ('rms_z', 'rms z'),
                          ('mean_z', 'mean z')):
            lines.append(f"{channel if key == 'spread_over_sigma' else '':18s} {name:6s} "
                         + ' '.join(f'{x:8.2f}' for x in stats[key]))
    return '\n'.join(lines)
