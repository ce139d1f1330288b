"""
Re-driving a real controller node over DDS from a recording (``bag replay-controller --dds``).

The installed controller executable is started, as `pendulum3d run` starts it (the scenario's
params file, then the run's overrides: the law, the ``--set`` values, dt), but on wall time
(``use_sim_time`` false: nothing publishes /clock, and the node's check that a stamp is not in
its future then always passes). This process publishes the recorded commands and states to it,
in their log-time order and as they were recorded (bytes), one state at a time, as the
lockstep plant does: once a command for a state's stamp (or a later one) has gone out, it
waits for that state's torque, up to `ANSWER_TIMEOUT`, before it publishes anything more. A
state no torque came for is counted as unanswered. Open loop, like the offline replay
(`pendulum3d_ros.analysis.replay`), which this must agree with.
"""

from dataclasses import dataclass
from dataclasses import field
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import time
from typing import Dict, Optional

from pendulum3d_ros.bag import leading_stamp_ns
from pendulum3d_ros.core import config
from pendulum3d_ros.ros import environment, final_report, msg_convert, qos, topics
from pendulum3d_ros.ros.final_report import ControllerReport
from pendulum3d_ros.ros.launch import LaunchError, READY_TIMEOUT
from pendulum3d_ros.ros.node_process.executor import make_executor
from pendulum3d_ros.ros.node_set import STOP_TIMEOUT
from pendulum3d_ros.ros.processes import node_command, REPORTS, tail
import rclpy
from rclpy.signals import SignalHandlerOptions
import yaml

#: [s] waited for the torque answering a state before going on to the next.
ANSWER_TIMEOUT = 2.0
#: [s] waited at the end for answers still on their way.
SETTLE = 0.5


@dataclass
class DdsAnswers:
    """The torques the controller node published, by stamp, and what it reported."""

    torques: Dict[int, tuple] = field(default_factory=dict)
    unanswered: int = 0
    resent_states: int = 0
    report: Optional[ControllerReport] = None      # the node's final report (None: none)
    log: Optional[Path] = None


def _overrides(path: Path, scenario: config.Scenario, parameters: dict) -> None:
    # The controller's `--set` values as the run gives them (config.route_assignments).
    values = {**config.route_assignments(parameters).get('controller', {}),
              'controller': scenario.controller.kind.value, 'use_sim_time': False}
    path.write_text(yaml.safe_dump({
        'controller': {'ros__parameters': values},
        '/**': {'ros__parameters': {'dt': scenario.dt}}}))


def replay_over_dds(scenario_name: str, scenario: config.Scenario, parameters: dict, inputs,
                    domain_id: Optional[int] = None, log_dir=None,
                    answer_timeout: float = ANSWER_TIMEOUT) -> DdsAnswers:
    """
    Publish `inputs` ((``'state'`` | ``'command'``, bytes), in order) to a controller node.

    :param scenario_name: the scenario's name or params file, as `pendulum3d run` takes it.
    :param scenario: it loaded with the law to run and `parameters` (the ``--set`` values).
    :raises LaunchError: when the controller does not come up, exits, or another node set
        publishes states or torques on the domain.
    """
    domain = environment.apply_to_this_process(domain_id)
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='pendulum3d-replay-'))
    logs.mkdir(parents=True, exist_ok=True)
    overrides = logs / 'overrides.yaml'
    _overrides(overrides, scenario, parameters)
    command = node_command('controller', [str(config.scenario_path(scenario_name)),
                                          str(overrides)])
    reports = final_report.clear(logs / REPORTS)
    answers = DdsAnswers(log=logs / 'controller.log')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('replay_driver', context=context,
                             start_parameter_services=False, enable_rosout=False)
    executor = make_executor(context)
    executor.add_node(node)

    def on_torque(data: bytes) -> None:
        try:
            ns, u = msg_convert.torque_from_bytes(data)
        except ValueError:
            return                                   # the node publishes finite torques
        answers.torques.setdefault(ns, tuple(u))

    state_pub = topics.create_publisher(node, 'state')
    command_pub = topics.create_publisher(node, 'command')
    torque_sub = topics.create_subscription(node, 'torque', on_torque, qos.LISTENER, raw=True)
    with open(answers.log, 'w') as log:
        log.write('$ ' + ' '.join(command) + '\n')
        log.flush()
        process = subprocess.Popen(command, env={**os.environ,
                                                 final_report.REPORTS_ENV: str(reports)},
                                   stdout=log,
                                   stderr=subprocess.STDOUT)
    try:
        _spin_until(executor, process, answers.log, READY_TIMEOUT, 'the controller to start',
                    lambda: state_pub.get_subscription_count() >= 1
                    and command_pub.get_subscription_count() >= 1
                    and torque_sub.get_publisher_count() >= 1)
        # This process's state publisher and the controller's torque one, and no other.
        if (node.count_publishers(node.resolve_topic_name('state')) > 1
                or node.count_publishers(node.resolve_topic_name('torque')) > 1):
            raise LaunchError(f'another node set publishes states or torques on '
                              f'ROS_DOMAIN_ID={domain}: stop it, or replay on another domain '
                              '(--domain-id N or ROS_DOMAIN_ID)')
        last_state = None
        waiting = []                 # stamps of states published, answer not yet awaited
        newest_command = None        # the newest command stamp published

        def await_answers(ready) -> None:
            """Wait for the torque of each waiting state whose command has gone out."""
            while waiting and (ready or newest_command is not None
                               and waiting[0] <= newest_command):
                ns = waiting.pop(0)
                deadline = time.monotonic() + answer_timeout
                while ns not in answers.torques and time.monotonic() < deadline:
                    if process.poll() is not None:
                        raise LaunchError(f'the controller exited with {process.returncode}; '
                                          f'see {answers.log}:\n{tail(answers.log)}')
                    executor.spin_once(timeout_sec=0.05)
                answers.unanswered += ns not in answers.torques

        for name, data in inputs:
            if name == 'command':
                command_pub.publish(data)
                try:
                    stamps = [ns for ns, _ in msg_convert.command_from_bytes(data)]
                except ValueError:
                    continue                     # the node refuses it too (its report says)
                newest_command = max([newest_command or stamps[-1]] + stamps)
            elif data == last_state:
                answers.resent_states += 1       # the node answers it as before
                continue
            else:
                last_state = data
                waiting.append(leading_stamp_ns(data))
                state_pub.publish(data)
            # As the lockstep plant does: the next state once this one is answered, which
            # it is as soon as its command (or a later one: a lost command) has gone out.
            await_answers(ready=False)
        await_answers(ready=True)
        deadline = time.monotonic() + SETTLE
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
        try:
            process.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    answers.report = final_report.read(reports).get('controller')
    return answers


def _spin_until(executor, process, log: Path, timeout: float, what: str, predicate) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if process.poll() is not None:
            raise LaunchError(f'the controller exited with {process.returncode} while waiting '
                              f'for {what}; see {log}:\n{tail(log)}')
        if time.monotonic() > deadline:
            raise LaunchError(f'timed out after {timeout:g} s waiting for {what}; see {log}')
        executor.spin_once(timeout_sec=0.05)
