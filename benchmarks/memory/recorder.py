"""
The recorder's memory after it lagged: what a stall of its main thread leaves behind.

Starts `pendulum3d run --mode realtime --no-viz` and two recorders beside it on the same topics,
as `pendulum3d run --record` starts one: the recorder as it is (its readers free each sample
once taken, free memory given back every flush period: `environment.free_reader_memory`,
`node_process.memory.return_free_memory`) and, as the baseline in the same run, the same recorder
without both. Both stall their main thread (the readers' Fast DDS threads keep receiving, as
when the load starves the recorder) for each of ``--stalls`` seconds, at the same instants,
and print their RSS every second. Prints, per recorder, the RSS before the first stall, some
seconds after each stall, and at the end.

    .venv/bin/python -m benchmarks.memory.recorder [--stalls 1,2,4,8] [--domain-id 140]
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

from benchmarks.procfs import rss_kib

WARM_UP = 15.0     # [s] before the first stall
AFTER = 12.0       # [s] of recording after each stall


def rss_mib() -> float:
    """Return this process's resident memory [MiB]."""
    return rss_kib(os.getpid()) / 1024


def child(output: str, stalls, fixed: bool) -> int:
    """Run one recorder with the stalls; print a JSON line per second."""
    from pendulum3d_ros.ros import environment
    environment.apply_to_this_process()
    if fixed:
        environment.free_reader_memory(os.environ)
    import rclpy
    from pendulum3d_ros.ros.node_process.executor import make_executor
    from pendulum3d_ros.ros.nodes import recorder
    if not fixed:
        recorder.return_free_memory = lambda: None
    rclpy.init(args=['--ros-args', '-p', f'output:={output}', '-p', 'use_sim_time:=true'])
    node = recorder.Recorder()
    executor = make_executor()
    executor.add_node(node)
    start = time.monotonic()
    plan = []
    at = WARM_UP
    for seconds in stalls:
        plan.append((at, seconds))
        at += seconds + AFTER
    next_print = 0.0
    while True:
        executor.spin_once(timeout_sec=recorder.POLL_PERIOD)    # as recorder.main turns
        node.take()
        now = time.monotonic() - start
        if plan and now >= plan[0][0]:
            print(json.dumps({'t': now, 'rss': rss_mib(), 'stall': plan[0][1]}), flush=True)
            time.sleep(plan.pop(0)[1])
        if now >= next_print:
            print(json.dumps({'t': now, 'rss': rss_mib(), 'messages': node.bag.message_count}),
                  flush=True)
            next_print = now + 1.0
        if not plan and now > at:
            break
    node.destroy_node()
    node.close()
    rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--stalls', default='1,2,4,8', help='stall lengths [s], comma-separated')
    parser.add_argument('--domain-id', type=int, default=140)
    parser.add_argument('--child', nargs=2, metavar=('OUTPUT', 'FIXED'), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    stalls = [float(s) for s in args.stalls.split(',')]
    if args.child:
        return child(args.child[0], stalls, args.child[1] == '1')
    from pendulum3d_ros.ros.environment import ros_environment
    env = ros_environment(args.domain_id)
    total = WARM_UP + sum(stalls) + AFTER * len(stalls)
    with tempfile.TemporaryDirectory(prefix='recorder-memory-') as tmp:
        loop = subprocess.Popen(
            [str(Path(sys.prefix, 'bin', 'pendulum3d')), 'run', '--mode', 'realtime',
             '--duration', str(round(total + 20)), '--no-viz'],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(3.0)
        recorders = {name: subprocess.Popen(
            [sys.executable, '-m', __spec__.name, '--stalls', args.stalls, '--child',
             str(Path(tmp, name)), fixed], env=env, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True)
            for name, fixed in (('as recorded', '1'), ('baseline', '0'))}
        lines = {name: [json.loads(line) for line in proc.stdout]
                 for name, proc in recorders.items()}
        for proc in recorders.values():
            proc.wait()
        loop.terminate()
        loop.wait()
    print(f'recorder RSS [MiB] around main-thread stalls of {args.stalls} s '
          f'(realtime loop, 1 kHz; {AFTER:.0f} s after each)')
    for name, samples in lines.items():
        stall_at = [i for i, s in enumerate(samples) if 'stall' in s]
        points = [samples[i]['rss'] for i in stall_at] + [samples[-1]['rss']]
        messages = samples[-1].get('messages', 0)
        print(f'  {name:12s} before each stall: '
              + ', '.join(f'{p:6.1f}' for p in points[:-1])
              + f'; end {points[-1]:6.1f}; growth {points[-1] - points[0]:+5.1f} '
              f'({messages} messages)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
