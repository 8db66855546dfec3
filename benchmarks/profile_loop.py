"""Where the closed loop's time goes: the paper cube's sim + controller under cProfile, each
part's share of the loop, and the per-call cost of the parts with a target, timed without
the profiler beside a bare `pin.aba` (ratios within this run; the machine is shared).

    python benchmarks/profile_loop.py [--json] [--duration S]
"""

import argparse
import cProfile
import json
import pstats
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_physics import contact_state  # noqa: E402
from loop import run_paper_cube  # noqa: E402

from space_id_common.paths import config_dir  # noqa: E402
from space_id_common.scenario import load_scenario  # noqa: E402
from space_id_control.controller import ContactController, controller_config  # noqa: E402
from space_id_sim.simulator import Simulator  # noqa: E402

# part -> (file suffix, function): cumulative time under the profiler
PARTS = {
    'physics step (contact included)': ('space_id_sim/world.py', 'step'),
    'contact evaluation': ('space_id_sim/world.py', '_contact'),
    'broadphase': ('space_id_sim/world.py', '_broadphase'),
    'sensors': ('space_id_sim/simulator.py', '_sample'),
    'controller law': ('space_id_control/controller.py', 'update'),
}
TARGETS_US = {'controller law': 100.0, 'contact evaluation': 10.0}


def profile_shares(duration: float) -> dict:
    """Each part's cumulative share of the profiled loop, and its calls."""
    profiler = cProfile.Profile()
    profiler.enable()
    run = run_paper_cube(duration)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = run.seconds
    out = {}
    for part, (suffix, function) in PARTS.items():
        found = [(calls, cumulative) for (path, _, name), (_, calls, _, cumulative, _)
                 in stats.items() if path.endswith(suffix) and name == function]
        calls = sum(c for c, _ in found)
        cumulative = sum(t for _, t in found)
        out[part] = {'share': cumulative / total, 'calls_per_sim_s': calls / duration}
    return out


def _median_us(function, repeats: int, calls: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        times.append((time.perf_counter() - start) / calls)
    return 1e6 * float(np.median(times))


def per_call(duration: float) -> dict:
    """Unprofiled cost of one controller update (over a recorded run's measurements) and of
    one contact evaluation with the four fingertips pressed in, beside one bare `aba` of the
    robot."""
    run = run_paper_cube(duration)
    controller = ContactController(run.robot, controller_config(run.scenario),
                                   run.scenario.control_dt)
    start = time.perf_counter()
    for m in run.measurements:
        controller.update(m)
    update_us = 1e6 * (time.perf_counter() - start) / len(run.measurements)
    scenario = replace(load_scenario(config_dir() / 'scenarios/paper_cube.yaml'), noise='none')
    sim = Simulator(scenario)
    world = sim.world
    q, v, qt, vt = contact_state(sim)
    world.set_state(q, v, qt, vt)
    world.evaluate_contact()
    active = world._contact(q, v, qt, vt).active
    contact_us = _median_us(lambda: world._contact(q, v, qt, vt), 7, 200)
    model, data, tau = world.model, world.model.createData(), np.zeros(world.model.nv)
    aba_us = _median_us(lambda: pin.aba(model, data, q, v, tau), 7, 200)
    return {'controller law': {'us': update_us, 'over_aba': update_us / aba_us},
            'contact evaluation': {'us': contact_us, 'over_aba': contact_us / aba_us,
                                   'active_spheres': int(active)},
            'bare aba': {'us': aba_us, 'over_aba': 1.0}}


def measure(duration: float) -> dict:
    return {'duration': duration, 'shares': profile_shares(duration),
            'per_call': per_call(duration), 'targets_us': TARGETS_US}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--duration', type=float, default=5.0)
    args = parser.parse_args(argv)
    result = measure(args.duration)
    if args.json:
        print(json.dumps(result))
        return 0
    for part, r in result['shares'].items():
        print(f"{part:34s} {100 * r['share']:5.1f} % of the loop, "
              f"{r['calls_per_sim_s']:,.0f} calls per simulated s")
    for part, r in result['per_call'].items():
        target = TARGETS_US.get(part)
        goal = f' (target <= {target:g} us)' if target else ''
        print(f"{part:34s} {r['us']:8.1f} us = {r['over_aba']:.1f} bare aba{goal}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
