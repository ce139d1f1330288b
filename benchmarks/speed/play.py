"""
`pendulum3d bag play` holding its pace: lateness at rate 1, the rate achieved above it.

Records a closed-loop run at 1 kHz (upright, GPTSMC, lockstep, `--duration` s of sim time,
the plant's /clock every step, so that the recorder's log times, the last /clock received,
are 1 ms apart; the bag's messages per second of log time are printed), or takes `--bag`,
then plays it into a recorder (a real subscriber of every topic, in its own process;
`--no-recorder`: none, so DDS sends nothing) at each of `--rates` (``max``: as fast as
possible), the player in this process. For each rate it prints how late
the messages went out against their absolute deadlines (p50, p99, max, ms), the rate achieved
(bag time over wall time) and messages per second; at the end, how many messages the recorder
got of those played. Before each rate it runs the floor: the same deadlines (the bag's distinct
log times at that rate), waited for as the player waits (sleep, then spin the last
`SPIN_NS`), nothing published: how late a paced Python loop wakes on this machine at this
moment, the limit the player's lateness is to be read against. Numbers only: nothing here
passes or fails.

    .venv/bin/python -m benchmarks.speed.play [--duration 10] [--rates 1,2,5,10,max]
        [--bag BAG] [--no-recorder] [--realtime-priority 10] [--quiet-below 0.5]
        [--domain-id 131] [--json FILE]
"""

import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from pendulum3d_ros import bag
from pendulum3d_ros.bag.playback_clock import Lateness
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.player import Player, PlayOptions, SPIN_NS


def parse_rates(text: str) -> list:
    return [math.inf if item == 'max' else float(item) for item in text.split(',')]


def floor(log_times, rate: float) -> dict:
    """Return the lateness (ms) of waiting for `log_times`' deadlines at `rate`, as the player."""
    lateness = Lateness()
    first = log_times[0]
    t0 = time.monotonic_ns()
    for log_time in log_times:
        deadline = t0 + round((log_time - first) / rate)
        while True:
            gap = deadline - time.monotonic_ns()
            if gap <= 0:
                break
            if gap > SPIN_NS:
                time.sleep((gap - SPIN_NS) * 1e-9)
        lateness.add(time.monotonic_ns() - deadline)
    return lateness.summary()


def wait_quiet(below, limit: float = 600.0) -> float:
    """Return the 1-minute load average, once below `below` (if given; `limit` s at most)."""
    deadline = time.monotonic() + limit
    while below is not None and os.getloadavg()[0] >= below and time.monotonic() < deadline:
        time.sleep(5.0)
    return os.getloadavg()[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0,
                        help='sim seconds of the recorded run (default 10)')
    parser.add_argument('--rates', type=parse_rates, default=parse_rates('1,2,5,10,max'))
    parser.add_argument('--bag', help='play this bag instead of recording one')
    parser.add_argument('--no-recorder', action='store_true',
                        help='play to no subscriber (the player alone)')
    parser.add_argument('--realtime-priority', type=int, default=0,
                        help='play under SCHED_FIFO at this priority (default 0: normal)')
    parser.add_argument('--domain-id', type=int, default=131)
    parser.add_argument('--quiet-below', type=float, metavar='LOAD',
                        help='before each rate, wait (10 min at most) until the 1-minute load '
                             'average is below LOAD: the machine is shared')
    parser.add_argument('--json', help='write the figures as JSON')
    args = parser.parse_args()
    domain = environment.apply_to_this_process(args.domain_id)
    work = Path(tempfile.mkdtemp(prefix='pendulum3d-bench-play-'))
    source = Path(args.bag) if args.bag else work / 'run'
    if not args.bag:
        print(f'recording {args.duration:g} s of upright/gptsmc at 1 kHz into {source}',
              file=sys.stderr)
        outcome = run_closed_loop(RunSpec('upright', duration=args.duration, domain=domain,
                                          record=str(source), logs=str(work / 'logs'),
                                          parameters={'torque_timeout': 120.0,
                                                      'clock_period': 1}, viz=False),
                                  progress=False)
        if outcome.messages:
            print('\n'.join(outcome.messages), file=sys.stderr)
            return 1
    summary = bag.summarize(source)
    span = (summary.end_time - summary.start_time) * 1e-9
    print(f'bag: {summary.message_count} messages on {len(summary.topics)} topics over '
          f'{span:.3f} s ({summary.message_count / span:.0f} messages/s of log time)')
    recorder = None if args.no_recorder else subprocess.Popen(
        [str(executable('recorder')), '--ros-args', '-p', f'output:={work / "replayed"}',
         '-p', 'discovery_period:=0.1'],
        env=dict(os.environ), stdout=open(work / 'recorder.log', 'w'), stderr=subprocess.STDOUT)
    log_times = sorted({message.log_time for message in bag.read_messages(source)})
    figures = {'bag_messages': summary.message_count, 'bag_s': span,
               'load_average': os.getloadavg(), 'rates': {}}
    played = 0
    try:
        print(f'{"rate":>6}  {"late p50 ms":>11}  {"p99 ms":>8}  {"max ms":>8}  '
              f'{"achieved":>9}  {"messages/s":>10}  {"floor p50":>9}  {"p99":>6}  load before')
        for number, rate in enumerate(args.rates):
            load = wait_quiet(args.quiet_below)
            paced = floor(log_times, rate) if math.isfinite(rate) else None
            options = PlayOptions(rate=rate, keyboard=False, ack_timeout=30.0,
                                  realtime_priority=args.realtime_priority,
                                  wait_for_subscribers=recorder is not None and number == 0)
            report = Player(source, options, out=open(os.devnull, 'w')).run()
            played += report.messages
            result = report.figures()
            name = 'max' if math.isinf(rate) else f'{rate:g}'
            # A rate given twice (rounds) keeps every round: '1', '1 (2)', ...
            rounds = sum(key.split(' ')[0] == name for key in figures['rates'])
            key = name if not rounds else f'{name} ({rounds + 1})'
            figures['rates'][key] = {**result, 'load_before': load, 'floor': paced}
            limit = (f'{paced["late_p50_ms"]:9.3f}  {paced["late_p99_ms"]:6.3f}' if paced
                     else f'{"-":>9}  {"-":>6}')
            print(f'{name:>6}  {result["late_p50_ms"]:11.3f}  {result["late_p99_ms"]:8.3f}  '
                  f'{result["late_max_ms"]:8.3f}  {result["achieved_rate"]:8.2f}x  '
                  f'{result["messages_per_s"]:10.0f}  {limit}  {load:.2f}')
    finally:
        if recorder is not None:
            time.sleep(1.0)
            recorder.send_signal(signal.SIGINT)
            recorder.wait(60)
    figures['played'] = played
    if recorder is not None:
        figures['recorded'] = bag.read_metadata(work / 'replayed')['message_count']
        print(f'the recorder got {figures["recorded"]} of the {played} messages played')
    print(f'load average at the start: {" ".join(f"{x:.2f}" for x in figures["load_average"])}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
