"""
Resident memory of every process of a running set over time: whether it stays flat.

Starts `pendulum3d run --duration 0 --record` (lockstep until stopped, recorder on), samples
the RSS of the launcher (with its run monitor) and of every node every 5 s, stops it with
SIGINT after `--seconds`, and prints the RSS at 15 s, at the end and the growth in between.

    .venv/bin/python -m benchmarks.memory.node_set [--seconds 600] [--domain-id N]
"""

import argparse
import signal
import subprocess
import sys
import tempfile
import time

from benchmarks.procfs import processes, rss_kib
from pendulum3d_ros.ros.environment import executable, ros_environment


def rss_mib(pid: int) -> int:
    return rss_kib(pid) // 1024


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=600.0, help='wall time to run [s]')
    parser.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='memory-bench-') as tmp:
        run = subprocess.Popen(
            [str(executable('pendulum3d')), 'run', '--duration', '0', '--record',
             f'{tmp}/bag', '--logs', tmp], env=ros_environment(args.domain_id),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        start, samples = time.monotonic(), []
        try:
            while time.monotonic() - start < args.seconds:
                time.sleep(5.0)
                pids = processes(run.pid, tmp)
                samples.append((time.monotonic() - start,
                                {name: rss_mib(pid) for name, pid in pids.items()}))
        finally:
            run.send_signal(signal.SIGINT)
            run.wait(timeout=120)
    early = next((rss for t, rss in samples if t >= 15.0), None)
    if early is None:
        print('run shorter than 15 s: nothing to compare', file=sys.stderr)
        return 1
    end_t, end = samples[-1]
    print(f'RSS [MiB] at 15 s: {early}')
    print(f'RSS [MiB] at {end_t:.0f} s: {end}')
    print('growth [MiB]: ' + ', '.join(f'{name} {end.get(name, 0) - value:+d}'
                                       for name, value in early.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
