"""PNG plots (headless matplotlib) of the campaigns: the calibration's normalised errors and
the envelope's targets against their bounds."""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_zscores(path: Path, zscores: dict[str, np.ndarray], names: tuple[str, ...]) -> Path:
    """Normalised errors (estimate - truth) / reported sigma per parameter and run, with the
    +-3 band: an honest uncertainty keeps almost every point inside."""
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for offset, (label, z) in zip((-0.2, 0.0, 0.2), zscores.items(), strict=False):
        if len(z):
            k = np.repeat(np.arange(len(names))[None, :], len(z), axis=0) + offset
            ax.plot(k.ravel(), z.ravel(), 'o', ms=3.5, alpha=0.7, label=label)
    ax.axhspan(-3, 3, color='0.9', zorder=0, label='3 sigma')
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel('(estimate - truth) / sigma')
    ax.grid(alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('calibration of the reported uncertainty (nominal noise)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_envelope(path: Path, cases: list[dict]) -> Path:
    """The envelope at a glance: each target by mass and spin, marked by its ending, and its
    inertia error against its Cramér-Rao bound."""
    marks = {'duration': ('o', 'tab:blue'), 'released': ('s', 'tab:green'),
             'stopped': ('x', 'tab:red')}
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for ending, (marker, color) in marks.items():
        group = [c for c in cases if c['ending']['ending'] == ending]
        if not group:
            continue
        left.scatter([c['mass'] for c in group], [c['spin'] for c in group], marker=marker,
                     color=color, label=f'{ending} ({len(group)})')
        done = [c for c in group if c['errors']]
        right.scatter([100 * c['bound']['inertia_rel_fro'] for c in done],
                      [100 * c['errors']['inertia_rel_fro'] for c in done], marker=marker,
                      color=color, label=ending)
    left.set_xlabel('target mass [kg]')
    left.set_ylabel('initial spin [rad/s]')
    left.set_title('ending of each generated target')
    left.legend(fontsize=8)
    limit = max([100 * c['bound']['inertia_rel_fro'] for c in cases if c['errors']] + [1.0])
    right.plot([0, 3 * limit], [0, 3 * limit], 'k--', lw=0.8, label='error = bound')
    right.set_xlabel('inertia bound (Cramér-Rao) [%]')
    right.set_ylabel('inertia error [%]')
    right.set_title('error against the floor the data allow')
    right.legend(fontsize=8)
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
