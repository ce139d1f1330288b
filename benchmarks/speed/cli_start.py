"""
How long `pendulum3d SUBCOMMAND --help` takes to start, against importing the core.

``python -m benchmarks.speed.cli_start [--repeat 7]``

Each command runs in a fresh interpreter (``python -m pendulum3d_ros.cli ... --help``,
output discarded), ``--repeat`` times, interleaved with the reference ``python -c 'import
pendulum3d_ros.core'`` so that both see the same load; the table gives the median wall time
of each and its ratio to the reference's median. A command's start is what its parser costs:
the implementation (rclpy, matplotlib, the batch simulator) loads only when it runs. Nothing
is asserted on time.
"""

import argparse
import statistics
import subprocess
import sys
import time

REFERENCE = ('-c', 'import pendulum3d_ros.core')
COMMANDS = (('simulate', '--help'), ('run', '--help'), ('param', 'get', '--help'),
            ('bag', 'info', '--help'), ('bag', 'metrics', '--help'), ('bag', 'plot', '--help'),
            ('study', 'montecarlo', '--help'), ('--help',))


def wall(args) -> float:
    """Return the wall time [s] of one fresh interpreter running ``args``."""
    started = time.perf_counter()
    subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=7, help='runs of each (default 7)')
    args = parser.parse_args(argv)
    times = {command: [] for command in COMMANDS}
    reference = []
    for _ in range(args.repeat):
        for command in COMMANDS:
            reference.append(wall(REFERENCE))
            times[command].append(wall(('-m', 'pendulum3d_ros.cli', *command)))
    base = statistics.median(reference)
    print(f'{"command":<36} {"median [s]":>10} {"/ core":>7}')
    print(f'{"python -c import pendulum3d_ros.core":<36} {base:>10.3f} {1.0:>7.2f}')
    for command, samples in times.items():
        median = statistics.median(samples)
        print(f'{"pendulum3d " + " ".join(command):<36} {median:>10.3f} {median / base:>7.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
