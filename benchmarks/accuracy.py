"""The simulator against physics (space_id_sim.verification): momentum drift through
impacts, the energy of an elastic impact, a head-on rebound against a 1-D reference.

    python benchmarks/accuracy.py [--json]
"""

import json
import sys

from space_id_common.paths import config_dir
from space_id_common.scenario import load_scenario
from space_id_sim.verification import elastic_energy_change, head_on_rebound, momentum_drift


def measure() -> dict:
    cube = load_scenario(config_dir() / 'scenarios' / 'paper_cube.yaml')
    return {'physics_dt': cube.physics_dt, 'integrator': 'midpoint',
            'momentum_drift_20s': momentum_drift(cube, 20.0),
            'elastic_impact': elastic_energy_change(cube),
            'head_on_rebound': head_on_rebound(cube.physics_dt)}


def main() -> int:
    result = measure()
    if '--json' in sys.argv:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
