"""What one DDS message costs its writer here, and the floor that puts under the graph.

A writer process publishes a serialised target Odometry (the largest message of a step,
as bytes: no conversion) at the control rate to 0, 1 and 3 reader processes, on the
measurement topics' QoS and the project's Fast DDS profile; its CPU time (every thread of
the process: the middleware's own too) per message, less that of the same paced loop
without publishing, as the ratio to the message with no reader, and as the share of a core
it takes at the sim's rate. From those, in the same run:

- the realtime sim's floor: each step it publishes /clock and four measurements to three
  readers (controller, estimator, recorder) and the contact wrench to one: its busy share
  cannot fall below what those publishes alone take;
- the lockstep graph's ceiling: each step the sim's six publishes and the controller's two
  commands (one reader each; the recorder's copies left out) happen one after another, so
  even with no computation at all a simulated second takes at least their wall time.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RATE = 200.0  # Hz: the control rate, at which the sim publishes its step's messages
MESSAGES = 1000
READERS = (0, 1, 3)
TOPIC = 'bench_dds/odom'
SIM_TO_THREE, SIM_TO_ONE, COMMANDS = 5, 1, 2  # messages per step (module docstring)


def _node(name: str):
    import rclpy

    from space_id_ros.node_tools import use_dds_profile

    use_dds_profile()
    rclpy.init()
    return rclpy.create_node(name)


def reader() -> None:
    """A reader process: takes the messages raw (no conversion) until stdin closes."""
    import threading

    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor

    from space_id_ros import contract
    from space_id_ros.qos import profile

    node = _node(f'bench_dds_reader_{os.getpid()}')
    node.create_subscription(Odometry, TOPIC, lambda _: None,
                             profile(contract.MEASUREMENT_QOS), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    print('ready', flush=True)
    while not done.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()


def writer(readers: int) -> None:
    """The writer process: waits for its readers, publishes, prints its CPU per message."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from space_id_ros import contract
    from space_id_ros.qos import profile

    node = _node('bench_dds_writer')
    publisher = node.create_publisher(Odometry, TOPIC, profile(contract.MEASUREMENT_QOS))
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = contract.WORLD_FRAME, contract.TARGET_FRAME
    msg.pose.covariance = np.eye(6).ravel()
    data = serialize_message(msg)
    deadline = time.monotonic() + 60.0
    while publisher.get_subscription_count() < readers:
        if time.monotonic() > deadline:
            raise SystemExit(f'bench_dds: {publisher.get_subscription_count()} of {readers} '
                             'readers matched in 60 s')
        time.sleep(0.01)
    time.sleep(1.0)  # discovery settles

    def paced(send: bool) -> float:
        """CPU s of MESSAGES ticks at RATE, publishing at each or not."""
        cpu = time.process_time()
        tick = time.monotonic()
        for _ in range(MESSAGES):
            if send:
                publisher.publish(data)
            tick += 1.0 / RATE
            time.sleep(max(0.0, tick - time.monotonic()))
        return time.process_time() - cpu

    idle = paced(False)  # the pacing's own cost, taken off
    busy = paced(True)
    print(json.dumps({'readers': readers, 'cpu_us': 1e6 * (busy - idle) / MESSAGES,
                      'pacing_us': 1e6 * idle / MESSAGES}), flush=True)


def measure(readers: int, env: dict) -> dict:
    command = [sys.executable, str(Path(__file__).resolve())]
    procs = [subprocess.Popen([*command, '--reader'], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=env)
             for _ in range(readers)]
    try:
        for proc in procs:
            if proc.stdout.readline().strip() != 'ready':
                raise RuntimeError('bench_dds: a reader did not start')
        out = subprocess.run([*command, '--writer', str(readers)], capture_output=True,
                             text=True, env=env, timeout=180, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:  # the readers leave when their stdin closes; one that does not is killed
        for proc in procs:
            proc.stdin.close()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def run() -> dict:
    from space_id_bringup.graph import private_environment, random_domain

    env = private_environment(random_domain())
    cpu = {}
    for readers in READERS:
        print(f'  {readers} reader(s) ...', file=sys.stderr, flush=True)
        cpu[readers] = measure(readers, env)['cpu_us']
    three, one = cpu[3], cpu[1]
    sim_floor = RATE * (SIM_TO_THREE * three + SIM_TO_ONE * one) * 1e-6
    step_floor = (SIM_TO_THREE * three + (SIM_TO_ONE + COMMANDS) * one) * 1e-6
    return {'cpu_us_per_message': {str(k): v for k, v in cpu.items()},
            'over_no_reader': {str(k): v / cpu[0] for k, v in cpu.items()},
            'share_of_a_core_at_rate': {str(k): RATE * v * 1e-6 for k, v in cpu.items()},
            'realtime_sim_busy_floor': sim_floor,
            'graph_rtf_ceiling': 1.0 / (RATE * step_floor), 'rate_hz': RATE}


def main() -> dict:
    r = run()
    per = r['cpu_us_per_message']
    print(f"DDS writer CPU per message: {per['0']:.0f} us with no reader, {per['1']:.0f} us "
          f"with one ({r['over_no_reader']['1']:.1f}x), {per['3']:.0f} us with three "
          f"({r['over_no_reader']['3']:.1f}x); floors from it: realtime sim busy share >= "
          f"{r['realtime_sim_busy_floor']:.2f} (target <= 0.5), lockstep graph real-time "
          f"factor <= {r['graph_rtf_ceiling']:.1f} (target >= 3)")
    return r


if __name__ == '__main__':
    if sys.argv[1:2] == ['--reader']:
        reader()
    elif sys.argv[1:2] == ['--writer']:
        writer(int(sys.argv[2]))
    else:
        main()
