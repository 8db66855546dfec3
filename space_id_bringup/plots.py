"""PNG plots (headless matplotlib) of run histories: one quantity per figure."""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from space_id_common.parameters import LABELS, UNITS  # noqa: E402

AXES = ('x', 'y', 'z')
STYLES = ('-', '--', ':', '-.')


def plot_quantity(path: Path, runs: dict[str, dict], key: str, ylabel: str, title: str,
                  scale: float = 1.0, components: tuple[str, ...] = AXES,
                  symlog: float | None = None) -> Path:
    """One figure: `key` of every run (label -> history arrays), a panel per component."""
    first = next(iter(runs.values()))[key]
    columns = 1 if np.ndim(first) == 1 else np.shape(first)[1]
    fig, axes = plt.subplots(columns, 1, figsize=(9, 2.2 + 1.8 * columns), sharex=True,
                             squeeze=False)
    for (label, history), style in zip(runs.items(), STYLES, strict=False):
        values = np.asarray(history[key]) * scale
        values = values[:, None] if values.ndim == 1 else values
        for i in range(columns):
            axes[i, 0].plot(history['t'], values[:, i], style, lw=1.2, label=label)
    for i in range(columns):
        name = components[i] if columns > 1 else ''
        axes[i, 0].set_ylabel(f'{ylabel} {name}'.strip())
        axes[i, 0].grid(alpha=0.3)
        if symlog:
            axes[i, 0].set_yscale('symlog', linthresh=symlog)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(loc='best', fontsize=8)
    axes[-1, 0].set_xlabel('time [s]')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


RUN_PLOTS = (
    # key, file stem, y label, title, scale
    ('distance', 'distance', 'distance [mm] (symlog)', 'fingertip-target signed distance '
     '(< 0: penetration)', 1e3),
    ('target_attitude', 'target_attitude', 'rotation vector [rad]', 'target attitude', 1.0),
    ('target_angular_velocity', 'target_angular_velocity', 'w [rad/s]',
     'target angular velocity (world axes)', 1.0),
    ('target_position', 'target_position', 'p [m]', 'target frame origin position', 1.0),
    ('target_velocity', 'target_velocity', 'v [m/s]', 'target frame origin velocity', 1.0),
    ('base_force', 'base_force', 'f [N]', 'base control force (base_link)', 1.0),
    ('base_torque', 'base_torque', 'tau [N m]', 'base control torque (base_link)', 1.0),
)


def plot_runs(out: Path, runs: dict[str, dict], prefix: str = '') -> list[str]:
    """The paper's Figs. 12-17 for each run, overlaid; returns the PNG paths."""
    paths = []
    for key, stem, ylabel, title, scale in RUN_PLOTS:
        symlog = 1.0 if key == 'distance' else None  # mm: sub-mm contact beside metres
        paths.append(str(plot_quantity(out / f'{prefix}{stem}.png', runs, key, ylabel, title,
                                       scale, symlog=symlog)))
    return paths


def plot_estimates(path: Path, estimates: dict, truth, title: str,
                   bound: dict | None = None) -> Path:
    """Each parameter's estimate over time with its reported 3-sigma band, the truth, and
    (given the run's Cramér-Rao bound) the truth +- 3 bound standard deviations: the band no
    estimator could be sure to beat with these data."""
    fig, axes = plt.subplots(5, 2, figsize=(11, 11), sharex=True)
    t = estimates['t']
    values, std = estimates['parameters'], estimates['parameters_std']
    true = truth.parameters
    for k, ax in enumerate(axes.T.ravel()):
        if len(t):
            band = np.where(np.isfinite(std[:, k]), 3.0 * std[:, k], np.nan)
            ax.fill_between(t, values[:, k] - band, values[:, k] + band, alpha=0.25,
                            label='3 sigma')
            ax.plot(t, values[:, k], lw=1.2, label='estimate')
            spread = max(abs(true[k]) * 0.2, 0.05 if k < 4 else 5.0)
            ax.set_ylim(true[k] - spread, true[k] + spread)
        ax.axhline(true[k], color='k', ls='--', lw=1.0, label='truth')
        if bound is not None:
            for sign in (-1.0, 1.0):
                ax.axhline(true[k] + sign * 3.0 * bound['std'][k], color='tab:red', ls=':',
                           lw=1.0, label='truth +- 3 x bound' if sign > 0 else None)
        ax.set_ylabel(f'{LABELS[k]} [{UNITS[k]}]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc='best', fontsize=8)
    axes[-1, 0].set_xlabel('time [s]')
    axes[-1, 1].set_xlabel('time [s]')
    fig.suptitle(f'{title}: estimate (CoM in the target frame, inertia about the CoM)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
