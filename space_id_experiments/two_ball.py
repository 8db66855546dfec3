"""Paper Sec. 3.1: the two-ball collision experiment, as a pure-Python simulation.

Why: the paper's damping contact law rests on one finding, reproduced here — a ball held
by a spring–damper bounces away from a heavy ball that runs into it (any spring
stiffness), while a ball held by a pure damper (zero stiffness) ends up riding along in
contact with it.

Setup (1-D). B1 (the robot's last link, 10 kg) starts at rest at x = 0, tied to a fixed
anchor at its rest position by a spring–damper: force on B1 = -k_s x1 - c_s v1.
B2 (the target, 1000 kg) starts ``gap`` away and moves toward B1 at 0.1 m/s. Contact is
Hunt–Crossley, ``F_n = max(0, K δ^n + D δ^n δ̇)``, equal and opposite on both balls.

Sign convention. One axis, positive pointing from B2 to B1 (the direction B2 initially
travels). Positions and speeds (``v1``, ``v2``, ``final_speed_*``) are signed along it:
B2 starts at +0.1 m/s; a positive speed moves a ball in B2's initial direction.
``distance = x1 - x2`` is the signed gap between the surfaces (negative = penetration),
so ``v1 - v2`` is the opening rate (positive = the balls move apart) and the penetration
rate is ``δ̇ = v2 - v1``. The contact force pushes B1 in +x and B2 in -x.

What "kept together" means here (zero spring). After the bounces die out the relative
speed is zero and the distance stays slightly negative: B2 keeps pressing on B1 because
the damper keeps braking B1. The pair is *not* at rest: it moves with a common speed
that decays like ``exp(-c t / (m1 + m2))`` (time constant ~10 s for c = 100), yielding
about ``m2 v0 / c`` in total. The metrics report this honestly: ``final_speed_*`` are
the (common, still non-zero) speeds, ``in_contact_at_end`` / ``final_contact_force``
show the contact is still loaded, and ``max_distance_after_settle`` shows the distance
never opened again once the relative speed had died out. One subtlety of the ideal model:
once the common speed has decayed to ~1e-8 m/s (after ~30 s for c = 500, minutes for
smaller c) the last micrometre of elastic penetration relaxes and gives B2 a recoil of
order 1e-8 m/s while the damper holds B1 at rest, so ``in_contact_at_end`` may be False
with a sub-micrometre ``final_distance``; ``last_contact_end`` then says when. That is
not a separation in the paper's sense (the 1 mm threshold of ``separated``), and it is
some 1e-7 of the ~0.06–0.1 m/s with which the target leaves a spring-held ball.
"""

from __future__ import annotations

import math
import pathlib
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from space_id_sim.contact import ContactLaw

# Paper Sec. 3.1 / docs/design.md defaults.
ROBOT_MASS = 10.0  # kg, B1
TARGET_MASS = 1000.0  # kg, B2
APPROACH_SPEED = 0.1  # m/s, B2 toward B1
GAP = 0.05  # m, initial surface distance
CONTACT_STIFFNESS = 1.0e6  # N/m^1.5
CONTACT_DAMPING = 100.0  # N·s/m^2.5
CONTACT_EXPONENT = 1.5
DURATION = 60.0  # s

# Outcome thresholds.
SEPARATION_DISTANCE = 1.0e-3  # m: "apart" means distance above +1 mm (docs/design.md)
SETTLE_SPEED = 1.0e-3  # m/s: relative speed "died out" below 1 mm/s

# Cases: spring stiffness sweep at damping 100, then the zero-spring damping sweep.
SPRING_SWEEP = (1.0e4, 1.0e3, 1.0e2, 0.0)
DAMPING_SWEEP = (50.0, 100.0, 200.0, 500.0)
SWEEP_DAMPING = 100.0


@dataclass(frozen=True)
class TwoBallCase:
    """One configuration of B1's spring–damper (N/m, N·s/m)."""

    spring: float
    damping: float

    @property
    def label(self) -> str:
        """Short label used in plot titles, file names and progress lines."""
        return f'k={self.spring:g} c={self.damping:g}'


def default_cases() -> list[TwoBallCase]:
    """The paper's cases: k_s in 1e4, 1e3, 1e2, 0 at c = 100, and c in 50–500 at k_s = 0."""
    cases = [TwoBallCase(k, SWEEP_DAMPING) for k in SPRING_SWEEP]
    cases += [TwoBallCase(0.0, c) for c in DAMPING_SWEEP if c != SWEEP_DAMPING]
    return cases


@dataclass
class TwoBallResult:
    """Time series and outcome metrics of one simulated case (see module doc for signs)."""

    case: TwoBallCase
    t: np.ndarray  # s, uniform samples
    distance: np.ndarray  # m, x1 - x2 (negative = penetration)
    v1: np.ndarray  # m/s, robot ball
    v2: np.ndarray  # m/s, target ball
    contact_starts: list[float] = field(default_factory=list)  # s, exact (event) times
    contact_ends: list[float] = field(default_factory=list)  # s, exact (event) times
    final_contact_force: float = 0.0  # N
    parameters: dict[str, float] = field(default_factory=dict)

    @property
    def impacts(self) -> int:
        """Number of contact episodes (transitions from no contact to contact)."""
        return len(self.contact_starts)

    @property
    def first_contact_time(self) -> float | None:
        """Time of the first contact onset, or None if the balls never touched."""
        return self.contact_starts[0] if self.contact_starts else None

    @property
    def last_contact_end(self) -> float | None:
        """End of the last contact episode if the balls are apart at the end, else None."""
        if self.distance[-1] > 0.0 and self.contact_ends:
            return self.contact_ends[-1]
        return None

    @property
    def separated(self) -> bool:
        """True if at the end the balls are apart (> +1 mm) and moving apart."""
        return bool(
            self.distance[-1] > SEPARATION_DISTANCE and self.v1[-1] - self.v2[-1] > 0.0
        )

    @property
    def settle_index(self) -> int | None:
        """First sample after first contact from which |v1 - v2| stays below 1 mm/s."""
        t0 = self.first_contact_time
        if t0 is None:
            return None
        after = np.flatnonzero(self.t >= t0)
        fast = np.flatnonzero(np.abs(self.v1[after] - self.v2[after]) >= SETTLE_SPEED)
        if fast.size == 0:
            return int(after[0])
        last = int(after[fast[-1]])
        return last + 1 if last + 1 < self.t.size else None

    @property
    def relative_speed_settle_time(self) -> float | None:
        """Time from first contact until |v1 - v2| stays below 1 mm/s for good, or None."""
        index = self.settle_index
        if index is None:
            return None
        return float(self.t[index] - self.first_contact_time)

    def metrics(self) -> dict[str, Any]:
        """JSON-ready outcome metrics of this case."""
        index = self.settle_index
        max_after = None if index is None else float(np.max(self.distance[index:]))
        return {
            'spring': float(self.case.spring),
            'damping': float(self.case.damping),
            'impacts': self.impacts,
            'separated': self.separated,
            'final_speed_robot': float(self.v1[-1]),
            'final_speed_target': float(self.v2[-1]),
            'relative_speed_settle_time': self.relative_speed_settle_time,
            'final_distance': float(self.distance[-1]),
            'first_contact_time': self.first_contact_time,
            'in_contact_at_end': bool(self.distance[-1] <= 0.0),
            'last_contact_end': self.last_contact_end,
            'final_contact_force': float(self.final_contact_force),
            'max_distance_after_settle': max_after,
            'duration': float(self.t[-1]),
        }


def hunt_crossley_force(
    delta: np.ndarray | float,
    delta_dot: np.ndarray | float,
    stiffness: float = CONTACT_STIFFNESS,
    damping: float = CONTACT_DAMPING,
    exponent: float = CONTACT_EXPONENT,
) -> np.ndarray | float:
    """Hunt–Crossley normal force ``max(0, K δ^n + D δ^n δ̇)``; zero for δ <= 0.

    The simulator's own contact law, so the experiment and the multibody world agree.
    Works on scalars (returns a float) and arrays (returns an array, broadcast).
    """
    law = ContactLaw(stiffness=stiffness, damping=damping, exponent=exponent)
    force = law.normal_force(np.asarray(delta, dtype=float), np.asarray(delta_dot, dtype=float))
    return float(force) if force.ndim == 0 else force


def simulate_case(
    spring: float,
    damping: float,
    *,
    duration: float = DURATION,
    gap: float = GAP,
    approach_speed: float = APPROACH_SPEED,
    robot_mass: float = ROBOT_MASS,
    target_mass: float = TARGET_MASS,
    contact_stiffness: float = CONTACT_STIFFNESS,
    contact_damping: float = CONTACT_DAMPING,
    contact_exponent: float = CONTACT_EXPONENT,
    sample_dt: float = 1.0e-3,
    rtol: float = 1.0e-9,
    atol: float = 1.0e-12,
    max_step: float = 1.0e-2,
) -> TwoBallResult:
    """Simulate one case with DOP853, restarting at every contact onset and end.

    The state is ``[x1, v1, distance, opening rate]`` so the small distance near contact
    is integrated directly rather than as a difference of two positions. Contact onsets
    and ends are located by terminal events (so ``impacts`` is exact) and the integrator
    restarts there, at the kink of ``δ^1.5``; ``max_step`` (10 ms, a fifth of a ~50 ms
    impact) keeps a step from jumping over a whole contact. Output is sampled every
    ``sample_dt`` from the dense output.
    """
    if duration <= 0.0 or sample_dt <= 0.0:
        raise ValueError('duration and sample_dt must be positive')
    if robot_mass <= 0.0 or target_mass <= 0.0:
        raise ValueError('masses must be positive')
    if spring < 0.0 or damping < 0.0:
        raise ValueError('spring and damping must be non-negative')
    k, c, m1, m2 = float(spring), float(damping), float(robot_mass), float(target_mass)
    big_k, big_d, n = float(contact_stiffness), float(contact_damping), float(contact_exponent)

    def contact_force(distance: float, opening: float) -> float:
        if distance >= 0.0:
            return 0.0
        dn = (-distance) ** n
        return max(0.0, big_k * dn - big_d * dn * opening)

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        x1, v1, dist, opening = y
        force = contact_force(dist, opening)
        a1 = (-k * x1 - c * v1 + force) / m1
        a2 = -force / m2
        return [v1, a1, opening, a1 - a2]

    def crossing(_t: float, y: np.ndarray) -> float:
        return y[2]

    crossing.terminal = True
    # atol per component: positions/speeds are O(0.01..1); the distance near contact is
    # O(1e-3) and shrinks further as the pair slows down, so it gets a tighter floor.
    atols = np.array([atol, atol, atol * 1e-3, atol])
    n_samples = int(math.ceil(duration / sample_dt - 1e-9)) + 1
    t_out = np.linspace(0.0, duration, n_samples)
    y_out = np.empty((4, n_samples))
    filled = 0

    t0 = 0.0
    y0 = np.array([0.0, 0.0, gap, -approach_speed])
    in_contact = gap < 0.0
    starts: list[float] = [0.0] if in_contact else []
    ends: list[float] = []
    while True:
        crossing.direction = 1.0 if in_contact else -1.0
        sol = solve_ivp(
            rhs, (t0, duration), y0, method='DOP853', events=crossing, dense_output=True,
            rtol=rtol, atol=atols, max_step=max_step,
        )
        if sol.status == -1:
            raise RuntimeError(f'two-ball integration failed at t={t0:.6g}: {sol.message}')
        t_end = float(sol.t[-1])
        stop = n_samples if sol.status == 0 else int(np.searchsorted(t_out, t_end, 'right'))
        if stop > filled:
            y_out[:, filled:stop] = sol.sol(t_out[filled:stop])
            filled = stop
        if sol.status == 0:
            break
        t0, y0 = t_end, np.array(sol.y_events[0][0], dtype=float)
        y0[2] = 0.0  # exactly on the surface; the direction flip keeps it from re-firing
        in_contact = not in_contact
        (starts if in_contact else ends).append(t0)

    x1, v1, dist, opening = y_out
    return TwoBallResult(
        case=TwoBallCase(k, c),
        t=t_out,
        distance=dist.copy(),
        v1=v1.copy(),
        v2=v1 - opening,
        contact_starts=starts,
        contact_ends=ends,
        final_contact_force=contact_force(float(dist[-1]), float(opening[-1])),
        parameters={
            'gap': float(gap), 'approach_speed': float(approach_speed),
            'robot_mass': m1, 'target_mass': m2, 'contact_stiffness': big_k,
            'contact_damping': big_d, 'contact_exponent': n,
        },
    )


def _plot_case(result: TwoBallResult, path: pathlib.Path) -> None:
    """Two panels, as in the paper's Figs. 3–8: distance, then both speeds, vs time."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax_d, ax_v) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    ax_d.plot(result.t, result.distance * 1e3, color='tab:blue')
    ax_d.axhline(0.0, color='0.5', lw=0.8)
    ax_d.set_yscale('symlog', linthresh=1e-2)  # linear within ±10 µm, so penetration shows
    ax_d.set_ylabel('distance B1–B2 [mm] (symlog)\n(negative = penetration)')
    ax_d.set_title(f'two-ball, {result.case.label} — impacts {result.impacts}, '
                   f'{"separated" if result.separated else "not separated"}')
    ax_v.plot(result.t, result.v1, label='B1 (robot, 10 kg)', color='tab:orange')
    ax_v.plot(result.t, result.v2, label='B2 (target, 1000 kg)', color='tab:green')
    ax_v.axhline(0.0, color='0.5', lw=0.8)
    ax_v.set_xlabel('time [s]')
    ax_v.set_ylabel('speed [m/s]\n(+ = B2 initial direction)')
    ax_v.legend(loc='best')
    for ax in (ax_d, ax_v):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_summary(results: list[TwoBallResult], path: pathlib.Path) -> None:
    """All distance curves on one symlog axis (metres of separation vs sub-mm contact)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5))
    for result in results:
        style = '-' if result.case.spring > 0.0 else '--'
        ax.plot(result.t, result.distance * 1e3, style, label=result.case.label)
    ax.axhline(0.0, color='0.5', lw=0.8)
    ax.set_yscale('symlog', linthresh=1.0)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('distance B1–B2 [mm] (symlog)')
    ax.set_title('two-ball: any spring separates (solid); zero spring keeps contact (dashed)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize='small')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _file_stem(case: TwoBallCase) -> str:
    return f'two_ball_k{case.spring:g}_c{case.damping:g}'.replace('+', '')


def run_two_ball(
    out_dir: pathlib.Path | None,
    duration: float = DURATION,
    *,
    cases: list[TwoBallCase] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every case; write one PNG per case and a summary PNG into ``out_dir`` if given.

    Returns ``{'cases': [metrics per case], 'plots': [PNG paths as str]}``, JSON-ready.
    Progress goes to stderr, one line per case.
    """
    cases = default_cases() if cases is None else list(cases)
    if out_dir is not None:
        out_dir = pathlib.Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
    results: list[TwoBallResult] = []
    plots: list[str] = []
    for i, case in enumerate(cases, start=1):
        if progress:
            print(f'two-ball: case {i}/{len(cases)} {case.label} ...', end='',
                  file=sys.stderr, flush=True)
        result = simulate_case(case.spring, case.damping, duration=duration)
        results.append(result)
        if out_dir is not None:
            path = out_dir / f'{_file_stem(case)}.png'
            _plot_case(result, path)
            plots.append(str(path))
        if progress:
            print(' done', file=sys.stderr, flush=True)
    if out_dir is not None and results:
        path = out_dir / 'two_ball_summary.png'
        _plot_summary(results, path)
        plots.append(str(path))
    return {'cases': [r.metrics() for r in results], 'plots': plots}


def _fmt(value: float | None, spec: str) -> str:
    return '-' if value is None else format(value, spec)


def format_table(result_dict: dict[str, Any]) -> str:
    """Human-readable table of the metrics returned by :func:`run_two_ball`."""
    header = (f'{"spring":>8} {"damping":>7} {"impacts":>7} {"separated":>9} '
              f'{"v_robot":>11} {"v_target":>11} {"settle[s]":>9} {"distance[m]":>12} '
              f'{"F_end[N]":>9}')
    lines = [header, '-' * len(header)]
    for m in result_dict['cases']:
        lines.append(
            f'{m["spring"]:>8g} {m["damping"]:>7g} {m["impacts"]:>7d} '
            f'{("yes" if m["separated"] else "no"):>9} '
            f'{m["final_speed_robot"]:>11.3e} {m["final_speed_target"]:>11.3e} '
            f'{_fmt(m["relative_speed_settle_time"], ".3f"):>9} '
            f'{m["final_distance"]:>12.4e} {_fmt(m.get("final_contact_force"), ".3g"):>9}'
        )
    lines.append('speeds: + = direction B2 initially moves (from B2 toward B1); '
                 'distance < 0 = penetration; settle = time from first contact until '
                 '|v1 - v2| stays < 1 mm/s')
    return '\n'.join(lines)


__all__ = [
    'TwoBallCase',
    'TwoBallResult',
    'default_cases',
    'format_table',
    'hunt_crossley_force',
    'run_two_ball',
    'simulate_case',
]
