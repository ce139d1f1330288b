"""
Speed of the batch engine against the scalar core, measured in one run, on one core.

Prints, for each batch size N (default 1000 and 4000) and each law, the batch engine's
trajectory-steps per second (N x steps / wall time of `simulate_batch`), the scalar core's
steps per second (`simulation.simulate`, one trajectory, same law and step), and their ratio,
each as the median of `--repeat` rounds taken back to back (the machine is shared). Upright
scenario, Euler at 1 ms, starts uniform on SO(3) with rates in [-1, 1]^3 rad/s (seed 0).

A round only counts if the engine computed what it is timed on: the first three trajectories
of the batch must equal the scalar core's from the same starts, every state to 1e-9; a
failed check is printed and makes the exit code 1. One process: no pool, no Dask.

    .venv/bin/python -m benchmarks.speed.batch [--n 1000 4000] [--sim-seconds 2] [--repeat 3]
"""

import argparse
from dataclasses import replace
import json
import os
import platform
import statistics
import sys

import numpy as np
from pendulum3d_ros.analysis.study import initial_conditions, study_scenario
from pendulum3d_ros.core.batch import simulate_batch
from pendulum3d_ros.core.simulation import simulate

CHECKED_ROWS = 3


def check(scenario, p0, w0, batch_result) -> float:
    """Return the largest state difference of the first rows against the scalar core."""
    worst = 0.0
    for i in range(CHECKED_ROWS):
        ref = simulate(replace(scenario, initial_state=(tuple(p0[i]), tuple(w0[i]))))
        p, w = ref.final_state
        worst = max(worst, float(np.max(np.abs(batch_result.final_p[i] - p))),
                    float(np.max(np.abs(batch_result.final_w[i] - w))))
    return worst


def measure(n: int, law: str, seconds: float, repeat: int) -> dict:
    scenario = study_scenario(law, duration=seconds)
    p0, w0 = initial_conditions(n, seed=0)
    batch_rates, scalar_rates, ratios, worst = [], [], [], 0.0
    for _ in range(repeat):
        result = simulate_batch(scenario, p0, w0, lift_limit=3.0)
        batch_rate = result.trajectory_steps_per_s
        scalar = simulate(replace(scenario, initial_state=(tuple(p0[0]), tuple(w0[0]))))
        scalar_rate = scalar.summary['steps'] / scalar.summary['wall_time_s']
        batch_rates.append(batch_rate)
        scalar_rates.append(scalar_rate)
        ratios.append(batch_rate / scalar_rate)
        worst = max(worst, check(scenario, p0, w0, result))
    return {'n': n, 'law': law, 'steps': result.steps,
            'batch_trajectory_steps_per_s': statistics.median(batch_rates),
            'batch_spread': [min(batch_rates), max(batch_rates)],
            'scalar_steps_per_s': statistics.median(scalar_rates),
            'ratio': statistics.median(ratios), 'max_state_difference': worst}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, nargs='+', default=[1000, 4000])
    parser.add_argument('--laws', nargs='+', default=['gptsmc', 'gsmc', 'gfntsmc'])
    parser.add_argument('--sim-seconds', type=float, default=2.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    print(f'# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'load {os.getloadavg()[0]:.2f}, numpy {np.__version__}, one process')
    print('| N | law | batch traj-steps/s (min-max) | scalar steps/s | ratio | '
          'max |state diff| |')
    print('|---|---|---|---|---|---|')
    rows, failed = [], False
    for n in args.n:
        for law in args.laws:
            row = measure(n, law, args.sim_seconds, args.repeat)
            rows.append(row)
            lo, hi = row['batch_spread']
            print(f'| {n} | {law} | {row["batch_trajectory_steps_per_s"]:,.0f} '
                  f'({lo:,.0f}-{hi:,.0f}) | {row["scalar_steps_per_s"]:,.0f} | '
                  f'{row["ratio"]:.1f} | {row["max_state_difference"]:.1e} |', flush=True)
            if not row['max_state_difference'] <= 1e-9:
                print(f'CHECK FAILED: N = {n}, {law}: batch differs from the scalar core by '
                      f'{row["max_state_difference"]:.3g}', file=sys.stderr)
                failed = True
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump(rows, stream, indent=2)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
