"""
Real time with `pendulum3d run`'s output into a pipe nobody reads, against one that is read.

A caller that reads the output only at the end lets the pipe fill; the launcher's progress
line writes from a thread of its own (`progress.ProgressLine`), so that a full pipe must not
hold up the run monitor, which reads the loop's topics. The pipe is shrunk to 4 KiB so that
it fills within seconds. Prints the fraction of steps on time in each 10 s window, unread
first, then read (doc/decisions/0014-progress-line-thread.md).

    .venv/bin/python -m benchmarks.experiments.unread_output [--seconds 90] [--domain-id 78]
"""

import argparse
import fcntl
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

from pendulum3d_ros.ros.environment import executable, ros_environment

REPORT = re.compile(r'\[plant\]: t = [\d.]+ s, (\d+) steps, \d+ steps/s wall \(target \d+\), '
                    r'on time (\d+)')


def drain(fd: int) -> None:
    """Read and drop everything from `fd`, in a thread, until its writers are gone."""
    def read_all():
        while os.read(fd, 65536):
            pass
    threading.Thread(target=read_all, daemon=True).start()


def on_time_windows(read: bool, seconds: float, domain: int, tmp: Path) -> list:
    """Run the set in real time for `seconds`; return the on-time fraction per 10 s."""
    read_end, write_end = os.pipe()
    fcntl.fcntl(write_end, fcntl.F_SETPIPE_SZ, 4096)
    logs = tmp / ('read' if read else 'unread')
    run = subprocess.Popen([str(executable('pendulum3d')), 'run', '--mode', 'realtime',
                            '--duration', '0', '--record', str(logs / 'bag'), '--logs',
                            str(logs)], env=ros_environment(domain), stdout=write_end,
                           stderr=write_end)
    os.close(write_end)
    if read:
        drain(read_end)
    windows, previous = [], None
    try:
        for _ in range(int(seconds // 10)):
            time.sleep(10.0)
            plant_log = logs / 'composed.log'     # real time runs composed by default
            reports = REPORT.findall(plant_log.read_text()) if plant_log.exists() else []
            if reports:
                steps, on_time = map(int, reports[-1])
                if previous and steps > previous[0]:
                    windows.append((on_time - previous[1]) / (steps - previous[0]))
                previous = (steps, on_time)
    finally:
        run.send_signal(signal.SIGINT)
        if not read:
            drain(read_end)
        run.wait(timeout=120)
    return windows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=90.0, help='wall time of each run [s]')
    parser.add_argument('--domain-id', type=int, default=78, help='ROS_DOMAIN_ID')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='unread-output-') as tmp:
        for read in (False, True):
            windows = on_time_windows(read, args.seconds, args.domain_id, Path(tmp))
            print(f'output {"read" if read else "unread"}: on time per 10 s '
                  + ' '.join(f'{w:.3f}' for w in windows), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
