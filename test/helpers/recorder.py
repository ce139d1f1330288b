"""The recorder node in a subprocess, and waiting on its subscriptions and acks."""

import contextlib
from pathlib import Path
import subprocess
import time

from pendulum3d_ros.ros import final_report
from pendulum3d_ros.ros.environment import executable, ros_environment
import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions


TIMEOUT = 20.0


# Reliable, and deep enough that no message is replaced before the recorder acknowledges it.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: A recorder's arguments leaving its own loop health (/diagnostics) out of the bag: the
#: tests of a recorder alone count what they sent.
WITHOUT_HEALTH = ('-p', 'exclude_topics:=[/rosout, /parameter_events, /diagnostics]')


def recorder_environment(domain_id: int, monkeypatch) -> dict:
    """Return the environment of a recorder process on `domain_id`; apply it to this process."""
    env = ros_environment(domain_id=domain_id)
    for name in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'AMENT_PREFIX_PATH'):
        monkeypatch.setenv(name, env[name])
    env['PYTHONUNBUFFERED'] = '1'
    return env


@contextlib.contextmanager
def publisher_node(name: str):
    """Yield a node `name` in a private context of this process (on its environment's domain)."""
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name, context=context)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=context)


class RecorderProcess:
    """The recorder in a subprocess, its log in a file."""

    #: Where the process starts (None: the test's working directory).
    cwd = None

    def __init__(self, env, output: Path, log: Path, *parameters):
        self.output = output
        self.log = log
        command = [*self.program(), '--ros-args',
                   '-p', f'output:={output}', '-p', 'discovery_period:=0.1', *WITHOUT_HEALTH]
        for parameter in parameters:
            command += ['-p', parameter]
        self._log_stream = open(log, 'w')
        self.reports = final_report.clear(log.parent / f'{log.stem}-reports')
        env = {**env, final_report.REPORTS_ENV: str(self.reports)}
        self.process = subprocess.Popen(command, env=env, cwd=self.cwd, stdout=self._log_stream,
                                        stderr=subprocess.STDOUT)

    def program(self) -> list:
        """Return the command that starts the recorder, before its ROS arguments."""
        return [str(executable('recorder'))]

    def text(self) -> str:
        return self.log.read_text()

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, signum) -> int:
        self.process.send_signal(signum)
        try:
            return self.process.wait(TIMEOUT)
        except subprocess.TimeoutExpired:
            self.process.kill()
            pytest.fail(f'recorder did not end on signal {signum}:\n{self.text()}')

    def close(self) -> None:
        if self.alive():
            self.process.kill()
            self.process.wait()
        self._log_stream.close()


def wait_until(predicate, what: str, recorder: RecorderProcess, timeout=TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if not recorder.alive():
            pytest.fail(f'recorder exited ({recorder.process.returncode}) while waiting for '
                        f'{what}:\n{recorder.text()}')
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}:\n{recorder.text()}')
        time.sleep(0.02)


def wait_matched(publishers: dict, recorder, minimum=None) -> None:
    for topic, publisher in publishers.items():
        needed = (minimum or {}).get(topic, 1)
        wait_until(lambda p=publisher, n=needed: p.get_subscription_count() >= n,
                   f'the recorder to subscribe to {topic}', recorder)


def wait_acked(publishers: dict) -> None:
    for topic, publisher in publishers.items():
        assert publisher.wait_for_all_acked(Duration(seconds=TIMEOUT)), topic
