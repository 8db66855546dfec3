"""Helpers for tests that talk to a live graph: a ROS node of the test's own, on its own
context and domain, spun in a background thread (as another servicing node would be)."""

import json
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

from space_id_common.paths import config_dir
from space_id_common.robot import urdf_path

# the estimator's robot as a parameter, for a test that feeds it without a sim or a bag
ROBOT_PARAMS = {'robot_description': urdf_path().read_text()}


def short_scenario(tmp: Path, duration: float, noise: str = 'nominal',
                   base: str = 'paper_cube', seed: int = 1) -> Path:
    """A copy of a shipped scenario with another duration, noise and seed (given whether or
    not the file sets them: targets A, B and C leave all three to the defaults)."""
    text = (config_dir() / 'scenarios' / f'{base}.yaml').read_text()
    wanted = {'duration': duration, 'noise': noise, 'seed': seed}
    lines = []
    for line in text.splitlines():
        key = line.split(':', 1)[0]
        if key in wanted:
            line = f'{key}: {wanted.pop(key)}'
        lines.append(line)
    lines += [f'{key}: {value}' for key, value in wanted.items()]
    path = tmp / f'{base}_{duration:g}s_{noise}.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return path


class SideNode:
    """An rclpy node with its own context, spinning in a thread until closed."""

    def __init__(self, name: str, domain: int, namespace: str | None = None) -> None:
        self.domain = domain
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context, namespace=namespace)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.05)
        return False

    def call(self, service_type, name: str, timeout: float = 10.0, request=None):
        client = self.node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(request if request is not None else service_type.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        return future.result() if future.done() else None

    def solve_until(self, samples: int, stall: float = 60.0) -> dict | None:
        """The estimator's ~/solve answer (JSON) once it has `samples` samples, polled every
        0.2 s for as long as its count keeps growing (a busy machine only takes longer);
        the last answer once it has not grown for `stall` s."""
        from std_srvs.srv import Trigger

        answer, count, since = None, -1, time.monotonic()
        while time.monotonic() - since < stall:
            result = self.call(Trigger, 'estimator/solve')
            answer = json.loads(result.message) if result else None
            # (an answer without samples: it still waits for the robot)
            taken = answer.get('samples', 0) if answer else 0
            if taken >= samples:
                break
            if taken > count:
                count, since = taken, time.monotonic()
            time.sleep(0.2)
        return answer

    def close(self) -> None:
        self._stop = True
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
