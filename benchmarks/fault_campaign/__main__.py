"""
The fault campaign: each family of faults tried N times on a real node set over DDS.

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
  (`benchmarks.procfs`), the Fast DDS shared memory the set maps, the step rate per window.

Prints one table (family, trials, outcome counts, crashes, hangs, lost); `--json FILE` writes
{"families": [{"name", "trials", "crashes", "hangs", "lost", "outcomes", ...}]}. Exit code 1
if anything crashed, hung, was lost or came out unexpected. Every run uses a ROS_DOMAIN_ID of its
own from `--domain-id` on, on loopback.

    .venv/bin/python -m benchmarks.fault_campaign [--quick] [--json FILE] [--only soak,...]
        [--soak-minutes 30] [--domain-id 150] [--seed 1]
"""

import argparse
import json
import math
import os
from pathlib import Path
import random
import sys
import tempfile
import time

from benchmarks.fault_campaign.inputs import messages, parameters
from benchmarks.fault_campaign.processes import processes_family, soak, storage
from benchmarks.fault_campaign.runs import Family

FAMILIES = ('parameters', 'messages', 'processes', 'storage', 'soak')


# --- the campaign --------------------------------------------------------------------------

RUNNERS = {'parameters': parameters, 'messages': messages, 'processes': processes_family,
           'storage': storage, 'soak': soak}


def format_table(families) -> str:
    rows = ['| family | trials | outcomes | crashes | hangs | lost |', '|---|---|---|---|---|---|']
    for f in families:
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(f.outcomes.items()))
        rows.append(f'| {f.name} | {f.trials} | {outcomes} | {f.crashes} | {f.hangs} | '
                    f'{f.lost} |')
    return '\n'.join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m benchmarks.fault_campaign',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='few trials per family and a short soak (the test suite form)')
    parser.add_argument('--json', metavar='FILE', help='write the families as JSON')
    parser.add_argument('--only', default=','.join(FAMILIES),
                        help='comma-separated families (default: all)')
    parser.add_argument('--soak-minutes', type=float, default=None,
                        help='soak length [min] (default 30, --quick 0.75)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='0-99',
                        help="the soak's plant and controller under SCHED_FIFO at this "
                        'priority (pendulum3d run --realtime-priority; default 0: off)')
    parser.add_argument('--domain-id', type=int, default=150,
                        help='first ROS_DOMAIN_ID; each run takes the next')
    parser.add_argument('--seed', type=int, default=1, help='random seed of the faults')
    parser.add_argument('--keep', metavar='DIR', help='keep logs and bags in DIR (new)')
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
    if args.keep:
        os.makedirs(args.keep)
    with tempfile.TemporaryDirectory(prefix='faults-') as scratch:
        tmp = args.keep or scratch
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
