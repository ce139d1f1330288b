"""
Speed of the lockstep closed loop against its ceiling, measured in one run.

Prints (a) the round-trip rate of a bare two-process rclpy ping-pong with the loop's QoS and
message types (the ceiling for one lockstep step, which needs at least one plant -> controller
-> plant round trip), (b) the lockstep loop's steps per second and real-time factor at
dt = 1 ms, (c) their ratio, (d) the same loop with the recorder and the recorder's cost, and
(e) the offline simulator for scale. Each figure is the median of --repeat runs, with the
spread; the machine is shared, so only ratios measured in the same run mean much.

    .venv/bin/python benchmarks/lockstep.py [--sim-seconds 5] [--repeat 3] [--json FILE]
"""

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pendulum3d_ros import rosenv  # noqa: E402
from pendulum3d_ros.config import load_scenario  # noqa: E402
from pendulum3d_ros.simulation import simulate  # noqa: E402
from pendulum3d_ros.tools.launcher import run_closed_loop  # noqa: E402
from pingpong import measure_round_trips  # noqa: E402


def machine() -> str:
    model = 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    import rclpy
    version = getattr(rclpy, '__version__', None)
    if version is None:
        from importlib.metadata import version as package_version
        version = package_version('ros-jazzy-rclpy')
    return (f'{os.cpu_count()} cores, {model}; Python {platform.python_version()}, '
            f'rclpy {version}; load average {os.getloadavg()[0]:.1f}')


def spread(values) -> str:
    return f'{statistics.median(values):8.1f}  (min {min(values):.1f}, max {max(values):.1f})'


def loop_rate(sim_seconds: float, domain_id: int, record: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_closed_loop(
            'upright', duration=sim_seconds, domain_id=domain_id, progress=False,
            log_dir=os.path.join(tmp, 'logs'), record=os.path.join(tmp, 'bag') if record
            else None, plant_parameters={'torque_timeout': 120.0})
    if outcome.messages:
        raise RuntimeError('; '.join(outcome.messages))
    return outcome.summary['steps'] / outcome.summary['wall_time_s']


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sim-seconds', type=float, default=5.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--round-trips', type=int, default=3000)
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    os.environ.update(rosenv.ros_environment())
    domain = int(os.environ['ROS_DOMAIN_ID'])
    print(f'machine: {machine()}')
    results = {'pingpong': [], 'lockstep': [], 'recorded': [], 'offline': []}
    for _ in range(args.repeat):
        results['pingpong'].append(
            measure_round_trips(args.round_trips, domain)['round_trips_per_s'])
        results['lockstep'].append(loop_rate(args.sim_seconds, domain, record=False))
        results['recorded'].append(loop_rate(args.sim_seconds, domain, record=True))
        offline = simulate(load_scenario('upright', duration=args.sim_seconds)).summary
        results['offline'].append(offline['steps'] / offline['wall_time_s'])
    ping, lock, rec = (statistics.median(results[k]) for k in ('pingpong', 'lockstep',
                                                               'recorded'))
    print(f'(a) bare ping-pong, round trips/s    {spread(results["pingpong"])}')
    print(f'(b) lockstep loop, steps/s           {spread(results["lockstep"])}'
          f'   real-time factor {lock / 1000:.2f} at dt = 1 ms')
    print(f'(c) lockstep / ping-pong             {lock / ping:8.2f}')
    print(f'(d) lockstep + recorder, steps/s     {spread(results["recorded"])}'
          f'   recorded / unrecorded {rec / lock:.2f}')
    print(f'(e) offline simulator, steps/s       {spread(results["offline"])}')
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
