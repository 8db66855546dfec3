"""One run configuration: every node's parameters derived from a scenario and a mode.

`space-id demo`, `launch/space_id.launch.py`, the in-process loop (`space-id run`) and the
demo's offline estimate all take what the nodes do from here, so a scenario key that
changes a node (row sources, sensors, noise, accuracy, release) reaches the graph exactly as
it reaches the in-process loop. The values are overrides on top of `config/nodes.yaml`.
"""

from dataclasses import dataclass
from pathlib import Path

from space_id_common.scenario import Scenario
from space_id_estimator.session import parameters_for
from space_id_ros import contract

# SCHED_FIFO priority of the control loop's nodes (sim, controller) in realtime mode: the
# default of ros2_control's controller manager (space_id_ros/realtime.py). Lockstep runs at
# normal scheduling: it has no deadline to meet, and a realtime thread that spins (the
# middleware's own, measured) takes both cores from the estimator and the recorder
REALTIME_PRIORITY = 50

# wall s the controller holds a measurement for the estimator's report (its
# identification_timeout), and the sim a step for the controller's command: long, since the
# lockstep result must not depend on the load
IDENTIFICATION_WAIT = 30.0

# simulated s the lockstep sim may run ahead of its readers' acknowledgement (the sim's
# reader_lead): a second of steps keeps the graph streaming, and no sample is ever lost
READER_LEAD = 1.0

@dataclass(frozen=True)
class GraphOptions:
    """How the graph runs, beside the scenario: the mode, the recording, the loop's
    scheduling (None: the mode's default, REALTIME_PRIORITY in realtime, 0 in lockstep)."""

    mode: str = 'lockstep'
    record: bool = True
    bag: str = ''
    storage: str = 'mcap'
    realtime_priority: int | None = None
    namespace: str = ''  # the graph's: its frames are prefixed with it (servicer/world)

    def priority(self) -> int:
        if self.realtime_priority is not None:
            return self.realtime_priority
        return REALTIME_PRIORITY if self.mode == 'realtime' else 0


def node_parameters(scenario: Scenario, path: str | Path,
                    options: GraphOptions = GraphOptions()) -> dict[str, dict]:
    """Every node's parameter overrides for `scenario` (read from `path`, which the sim and
    the controller load themselves): node name -> {parameter: value}; the recorder only
    when recording."""
    sim_time = {'use_sim_time': True}
    loop = {'realtime_priority': options.priority()}
    prefix = contract.frame_prefix_of(options.namespace)
    frames = contract.prefixed(contract.DEFAULT_FRAMES, prefix)
    # the frames the sim names, as the controller and the estimator expect them
    framed = contract.frame_parameters(frames)
    estimator = {**parameters_for(scenario), **framed}
    readers = 3 if options.record else 2  # of every measurement topic: controller, estimator
    params = {
        # the managed nodes wait for their transitions (the demo, the launch file drive them)
        'contact_controller': {**sim_time, **loop, 'scenario': str(path),
                               'wait_for_command_readers': 2 if options.record else 1,
                               'identification_timeout': IDENTIFICATION_WAIT,
                               # the estimator's reports come at its publish_period
                               'identification_period': estimator['publish_period'],
                               **framed, 'autostart': False},
        'estimator': {**sim_time, **estimator, 'autostart': False},
        'sim': {**loop, 'scenario': str(path), 'mode': options.mode,
                'wait_for_subscribers': readers,
                'wait_for_all_readers': 1 if options.record else 0,
                'reader_lead': READER_LEAD, 'frame_prefix': prefix},
    }
    if scenario.controller.release_when_identified:
        # the controller holds a measurement until the estimator's report of the step before:
        # the sim waits longer than that for the command before it counts a deadline miss
        params['sim']['command_timeout'] = IDENTIFICATION_WAIT + 1.0
    if options.record:
        params['bag_recorder'] = {**sim_time, 'output': options.bag,
                                  'storage': options.storage}
    return params
