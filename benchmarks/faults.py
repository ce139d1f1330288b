"""
The fault campaign (issue 10): each family of faults tried N times on a real node set over DDS.

- parameters: random bad sets through the parameter services; each must be refused with a
  reason naming parameter, value and bound, and the loop must equal an undisturbed run.
- messages: a hostile second publisher on state, command and torque (non-finite and huge
  numbers, zero and non-unit quaternions, wrong frame ids, stale, duplicate and future stamps,
  cut-off bytes, bursts); the plant's state and every torque must stay finite, every rejection
  be counted in the nodes' final reports, and the loop resume.
- processes: SIGKILL or SIGSTOP-then-SIGCONT of controller, reference, recorder or run monitor
  at a random instant; `pendulum3d run` must end (never hang) with a message and exit code
  naming the node, and the bag must hold, after `bag reindex` if needed, every state the plant
  published up to its last closed chunk.
- storage: the recorder writing into a full tmpfs and into a folder that disappears; a clear
  error, the bag up to then readable.
- soak: `pendulum3d run --mode realtime --record` for `--soak-minutes`; RSS of every process
  (benchmarks/memory.py), the Fast DDS shared memory the set maps, the step rate per window.

Prints one table (family, trials, outcome counts, crashes, hangs, lost); `--json FILE` writes
{"families": [{"name", "trials", "crashes", "hangs", "lost", "outcomes", ...}]}. Exit code 1
if anything crashed, hung, was lost or came out unexpected. Every run uses a ROS_DOMAIN_ID of its
own from `--domain-id` on, on loopback.

    .venv/bin/python benchmarks/faults.py [--quick] [--json FILE] [--only soak,...]
        [--soak-minutes 30] [--domain-id 150] [--seed 1]
"""

import argparse
from collections import Counter
import json
import math
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import tempfile
import time

from pendulum3d_ros.bag import summarize
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.launch import final_reports

sys.path.insert(0, str(Path(__file__).resolve().parent))
from memory import processes, rss_kib  # noqa: E402, I100

FAMILIES = ('parameters', 'messages', 'processes', 'storage', 'soak')
_REPORT_LINE = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[plant\]: t = [\d.]+ s, (\d+) steps')
END_TIMEOUT = 120.0         # [s] for a stopped run to end before it counts as hung


class Family:
    """What one family of faults produced: trials, outcome counts, crashes, hangs, lost."""

    def __init__(self, name: str):
        self.name, self.trials, self.crashes, self.hangs, self.lost = name, 0, 0, 0, 0
        self.outcomes = Counter()
        self.problems = []           # what was unexpected, one line each
        self.figures = {}

    def problem(self, text: str) -> None:
        self.problems.append(text)
        print(f'  {self.name}: {text}', file=sys.stderr)

    def as_dict(self) -> dict:
        return {'name': self.name, 'trials': self.trials, 'crashes': self.crashes,
                'hangs': self.hangs, 'lost': self.lost, 'outcomes': dict(self.outcomes),
                'problems': self.problems, **({'figures': self.figures} if self.figures else {})}


def tracebacks(logs: Path) -> list:
    """Return the names of the node logs in `logs` that hold a Python traceback."""
    return sorted(p.stem for p in logs.glob('*.log')
                  if 'Traceback (most recent call last)' in p.read_text(errors='replace'))


def pendulum3d_run(domain: int, *args) -> subprocess.Popen:
    return subprocess.Popen([str(executable('pendulum3d')), 'run', *args],
                            env=ros_environment(domain), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def end_run(run: subprocess.Popen, family: Family, send=signal.SIGINT):
    """Stop `run` (SIGINT) and return (exit code, stderr); a run that does not end hangs."""
    if send is not None and run.poll() is None:
        run.send_signal(send)
    try:
        _, err = run.communicate(timeout=END_TIMEOUT)
    except subprocess.TimeoutExpired:
        family.hangs += 1
        family.problem(f'pendulum3d run did not end within {END_TIMEOUT:g} s: killed')
        run.kill()
        _, err = run.communicate()
    return run.returncode, err


def topic_count(bag: Path, topic: str) -> int:
    return next((t.message_count for t in summarize(bag).topics if t.name == topic), 0)


# --- soak --------------------------------------------------------------------------------

def shm_mapped(pids) -> dict:
    """Return {path: size} of the /dev/shm files the processes `pids` map."""
    found = {}
    for pid in pids:
        try:
            maps = Path(f'/proc/{pid}/maps').read_text()
        except OSError:
            continue
        for path in {line.split(None, 5)[5] for line in maps.splitlines()
                     if '/dev/shm/' in line and len(line.split(None, 5)) == 6}:
            try:
                found[path] = os.stat(path).st_size
            except OSError:
                pass
    return found


def step_rates(plant_log: Path, window: float) -> list:
    """Return the plant's steps per wall second in consecutive windows of `window` s."""
    points = [(float(t), int(n)) for t, n in _REPORT_LINE.findall(plant_log.read_text())]
    rates, start = [], None
    for t, n in points:
        if start is None:
            start = (t, n)
        elif t - start[0] >= window:
            rates.append((n - start[1]) / (t - start[0]))
            start = (t, n)
    return rates


def soak(family: Family, args, domains, tmp: Path) -> None:
    """One real-time run with the recorder, sampled until `--soak-minutes` have passed."""
    seconds = args.soak_minutes * 60.0
    warm = min(60.0, seconds / 3)            # growth counts from the first minute on
    period = 5.0 if seconds > 300 else 2.0
    logs, bag = tmp / 'soak-logs', tmp / 'soak-bag'
    family.trials += 1
    shm_files_before = len(os.listdir('/dev/shm'))
    run = pendulum3d_run(next(domains), '--mode', 'realtime', '--duration', '0', '--record',
                         str(bag), '--logs', str(logs))
    start, samples = time.monotonic(), []
    while time.monotonic() - start < seconds and run.poll() is None:
        time.sleep(period)
        pids = processes(run.pid, str(logs))
        samples.append((time.monotonic() - start, {n: rss_kib(p) for n, p in pids.items()},
                        shm_mapped(pids.values())))
    code, err = end_run(run, family)
    family.crashes += len(tracebacks(logs))
    if code != 0:
        family.crashes += 1
        family.problem(f'pendulum3d run exited with {code}: {err.strip()[-400:]}')
    early = next(((rss, shm) for t, rss, shm in samples if t >= warm), None)
    if early is None:
        family.problem('the run ended before the first minute: nothing to compare')
        return
    _, end, end_shm = samples[-1]
    growth = {n: (end.get(n, 0) - v) / 1024 for n, v in early[0].items()}
    rates = step_rates(logs / 'plant.log', 60.0 if seconds > 300 else 10.0)
    plant = final_reports(logs / 'plant.log').get('plant', {})
    states = topic_count(bag, '/state')
    # The plant publishes the state at t_0 and after every step.
    family.lost += max(0, plant.get('steps', 0) + 1 - states)
    shm_growth = (len(end_shm) - len(early[1]), (sum(end_shm.values()) - sum(early[1].values()))
                  / 2 ** 20)
    drift = (rates[-1] - rates[0]) if len(rates) >= 2 else float('nan')
    family.figures = {
        'minutes': round((samples[-1][0]) / 60.0, 2), 'mode': 'realtime', 'dt': 0.001,
        'rss_mib_after_warmup': {n: round(v / 1024, 1) for n, v in early[0].items()},
        'rss_mib_end': {n: round(v / 1024, 1) for n, v in end.items()},
        'rss_growth_mib': {n: round(v, 1) for n, v in growth.items()},
        'shm_files_mapped': [len(early[1]), len(end_shm)],
        'shm_mib_mapped': [round(sum(early[1].values()) / 2 ** 20, 1),
                           round(sum(end_shm.values()) / 2 ** 20, 1)],
        'dev_shm_files_machine': [shm_files_before, len(os.listdir('/dev/shm'))],
        'steps_per_s_first_window': rates[0] if rates else None,
        'steps_per_s_last_window': rates[-1] if rates else None,
        'steps_per_s_min_max': [min(rates), max(rates)] if rates else None,
        'plant': {k: plant.get(k) for k in ('steps', 'on_time', 'late', 'missing',
                                            'latency_p50_ms', 'latency_p99_ms')},
        'bag_states': states}
    checks = {'rss flat (<= 10 MiB)': max(growth.values()) <= 10.0,
              'shm flat': shm_growth[0] <= 0 and shm_growth[1] <= 0.0,
              'rate steady (drift <= 1 %)': abs(drift) <= 0.01 * 1000.0,
              'exit 0, bag complete': code == 0 and summarize(bag).complete}
    for name, ok in checks.items():
        family.outcomes[name if ok else f'NOT {name}'] += 1
        if not ok:
            family.problem(f'{name} failed: {family.figures}')


# --- the campaign --------------------------------------------------------------------------

RUNNERS = {'soak': soak}


def format_table(families) -> str:
    rows = ['| family | trials | outcomes | crashes | hangs | lost |', '|---|---|---|---|---|---|']
    for f in families:
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(f.outcomes.items()))
        rows.append(f'| {f.name} | {f.trials} | {outcomes} | {f.crashes} | {f.hangs} | '
                    f'{f.lost} |')
    return '\n'.join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='few trials per family and a short soak (the test suite form)')
    parser.add_argument('--json', metavar='FILE', help='write the families as JSON')
    parser.add_argument('--only', default=','.join(FAMILIES),
                        help='comma-separated families (default: all)')
    parser.add_argument('--soak-minutes', type=float, default=None,
                        help='soak length [min] (default 30, --quick 0.75)')
    parser.add_argument('--domain-id', type=int, default=150,
                        help='first ROS_DOMAIN_ID; each run takes the next')
    parser.add_argument('--seed', type=int, default=1, help='random seed of the faults')
    args = parser.parse_args(argv)
    chosen = [name.strip() for name in args.only.split(',') if name.strip()]
    unknown = sorted(set(chosen) - set(FAMILIES))
    if unknown:
        parser.error(f'unknown families {unknown}: choose from {", ".join(FAMILIES)}')
    if args.soak_minutes is None:
        args.soak_minutes = 0.75 if args.quick else 30.0
    args.random = random.Random(args.seed)
    domains = iter(range(args.domain_id, 233))
    families = []
    with tempfile.TemporaryDirectory(prefix='faults-') as tmp:
        for name in FAMILIES:
            if name not in chosen:
                continue
            family = Family(name)
            print(f'== {name}', file=sys.stderr, flush=True)
            started = time.monotonic()
            folder = Path(tmp) / name
            folder.mkdir()
            RUNNERS[name](family, args, domains, folder)
            family.figures.setdefault('wall_s', round(time.monotonic() - started, 1))
            families.append(family)
    print(format_table(families))
    if args.json:
        Path(args.json).write_text(json.dumps(
            _plain({'families': [f.as_dict() for f in families]}), indent=2) + '\n')
    return 1 if any(f.crashes or f.hangs or f.lost or f.problems for f in families) else 0


def _plain(value):
    """Return `value` with non-finite floats as strings ('inf'), so that the JSON is strict."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value) if isinstance(value, float) and not math.isfinite(value) else value


if __name__ == '__main__':
    sys.exit(main())
