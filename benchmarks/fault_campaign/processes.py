"""
The campaign's faults of processes and storage, and its soak.

Killed or stopped nodes; a full or vanished bag folder; a long real-time run.
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

from benchmarks.fault_campaign.runs import DT_NS, end_run, Family, final_reports, gone
from benchmarks.fault_campaign.runs import missing_states
from benchmarks.fault_campaign.runs import pendulum3d_run, topic_count, tracebacks, wait_for
from benchmarks.procfs import processes, rss_kib
from pendulum3d_ros.bag import reindex, summarize

_REPORT_LINE = re.compile(r'\[INFO\] \[(\d+\.\d+)\] \[plant\]: t = [\d.]+ s, (\d+) steps')


# --- processes ---------------------------------------------------------------------------

def processes_family(family: Family, args, domains, tmp: Path) -> None:
    """SIGKILL, or SIGSTOP then SIGCONT, one process of a recorded run at a random instant."""
    rng = args.random
    trials = [(node, how) for how in ('SIGKILL', 'SIGSTOP') for node in
              ('controller', 'reference', 'recorder', 'monitor')] * (1 if args.quick else 3)
    for index, (node, how) in enumerate(trials):
        folder = tmp / f'{index}-{node}-{how}'
        logs, bag = folder / 'logs', folder / 'bag'
        family.trials += 1
        run = pendulum3d_run(next(domains), '--duration', '4', '--record', str(bag),
                             '--logs', str(logs))
        if not wait_for(logs / 'plant.log', 'starting'):
            end_run(run, family)
            family.problem(f'{node} {how}: the set did not start')
            continue
        time.sleep(rng.uniform(0.1, 1.5))
        pids = processes(run.pid, str(logs))
        pid = run.pid if node == 'monitor' else pids[node]
        if how == 'SIGKILL':
            os.kill(pid, signal.SIGKILL)
        else:
            os.kill(pid, signal.SIGSTOP)
            time.sleep(rng.uniform(0.5, 3.0))
            os.kill(pid, signal.SIGCONT)
        code, err = end_run(run, family, send=None)
        if not gone(pids.values()):
            family.hangs += 1
            family.problem(f'{node} {how}: node processes left running')
        family.crashes += len(tracebacks(logs))
        named = f'{node} exited with -9' in err
        if how == 'SIGKILL' and node != 'monitor':
            ok = code == 1 and named
            label = 'exit 1 naming the node' if ok else f'exit {code}, node not named'
        elif how == 'SIGKILL':
            ok, label = code == -9, 'launcher killed, every node ended'
        elif code == 1 and node == 'recorder' and 'the recorder lost' in err:
            # Stopped longer than the writers keep (100 messages a topic): what it missed is
            # counted and the run says so.
            ok, label = True, 'exit 1 naming what the recorder lost'
        else:
            ok, label = code == 0, 'run finished, exit 0' if code == 0 else f'exit {code}'
        if not ok:
            family.problem(f'{node} {how}: {label}: {err.strip()[-300:]}')
        if (bag / 'metadata.yaml').exists() and summarize(bag).complete:
            state = 'bag complete'
        else:
            reindex(bag)
            state = 'bag recovered by reindex'
        recorder = final_reports(logs).get('recorder')
        missing_states(family, bag, recorder=recorder)
        stalled = (recorder or {}).get('stalls')
        family.outcomes[f'{node} {how}: {label}, {state}'
                        + (', the recorder said it stalled' if stalled else '')] += 1


# --- storage -----------------------------------------------------------------------------

def storage(family: Family, args, domains, tmp: Path) -> None:
    """Record into a full 2 MB tmpfs, into a folder removed, and into one moved."""
    for index, case in enumerate(('full filesystem', 'folder removed', 'folder moved')
                                 * (1 if args.quick else 2)):
        folder = tmp / f'{index}'
        target, logs = folder / 'target', folder / 'logs'
        target.mkdir(parents=True)
        family.trials += 1
        if case == 'full filesystem':
            subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(target)],
                           check=True)
        try:
            run = pendulum3d_run(next(domains), '--duration', '8', '--record',
                                 str(target / 'bag'), '--logs', str(logs))
            if case != 'full filesystem' and wait_for(logs / 'plant.log', 'starting'):
                time.sleep(1.0)
                if case == 'folder removed':
                    shutil.rmtree(target)
                else:
                    target.rename(folder / 'moved')
            code, err = end_run(run, family, send=None)
            family.crashes += len(tracebacks(logs))
            if not (logs / 'recorder.log').exists():
                family.problem(f'{case}: the set did not start (exit {code}): {err[-600:]}')
                continue
            log = (logs / 'recorder.log').read_text(errors='replace')
            cause = {'full filesystem': 'No space left on device'}.get(
                case, 'removed or moved while it was written')
            clear = (code == 1 and 'recorder exited with 2' in err and cause in log
                     and 'bag reindex' in log)
            bag = {'folder moved': folder / 'moved' / 'bag', 'folder removed': None}.get(
                case, target / 'bag')
            readable = ''
            if bag is not None:
                copy = folder / 'copy'
                shutil.copytree(bag, copy)
                reindex(copy)
                missing = missing_states(family, copy)
                readable = (', bag readable up to the error' if topic_count(copy, '/state')
                            and not missing else ', bag NOT readable')
            family.outcomes[f'{case}: ' + ('clear error, exit 1 naming recorder' if clear
                                           else 'NO clear error') + readable] += 1
            if not clear:
                family.problem(f'{case}: exit {code}; {err.strip()[-300:]}; log: {log[-500:]}')
        finally:
            if case == 'full filesystem':
                subprocess.run(['umount', str(target)], check=False)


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
                         str(bag), '--logs', str(logs),
                         '--realtime-priority', str(args.realtime_priority))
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
    # Real time runs plant, controller and reference composed by default: one log.
    rates = step_rates(logs / 'composed.log', 60.0 if seconds > 300 else 10.0)
    plant = final_reports(logs).get('plant', {})
    states = topic_count(bag, '/state')
    recorder = final_reports(logs).get('recorder', {})
    # Every state up to the newest the plant published (a signal may come between a step
    # and the state after it).
    missing_states(family, bag, plant.get('last_state_ns', -DT_NS) // DT_NS + 1, recorder)
    shm_growth = (len(end_shm) - len(early[1]), (sum(end_shm.values()) - sum(early[1].values()))
                  / 2 ** 20)
    drift = (rates[-1] - rates[0]) if len(rates) >= 2 else float('nan')
    family.figures = {
        'minutes': round((samples[-1][0]) / 60.0, 2), 'mode': 'realtime', 'dt': 0.001,
        'scheduling': plant.get('scheduling'),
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
        'bag_states': states, 'recorder_stalls': [recorder.get('stalls'),
                                                  recorder.get('stalled_s')],
        'recorder_lost': recorder.get('lost')}
    checks = {'rss flat (<= 10 MiB)': max(growth.values()) <= 10.0,
              'shm flat': shm_growth[0] <= 0 and shm_growth[1] <= 0.0,
              'rate steady (drift <= 1 %)': abs(drift) <= 0.01 * 1000.0,
              'exit 0, bag complete': code == 0 and summarize(bag).complete}
    for name, ok in checks.items():
        family.outcomes[name if ok else f'NOT {name}'] += 1
        if not ok:
            family.problem(f'{name} failed: {family.figures}')
