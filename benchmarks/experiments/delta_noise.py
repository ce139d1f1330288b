"""
The delta of the GPTSMC's regularized g_p1 under sensor noise: chattering against sigma.

For each delta and each noise sigma (sigma rad on the attitude, sigma rad/s on the rate),
runs the upright GPTSMC from `--n` seeded random starts on the batch engine and prints, per
(delta, sigma): the median over runs of the applied torque's total variation per second over
the last `--window` seconds (chattering: the noise alone, through a Lipschitz law, gives a
variation that grows with sigma; a law whose slope blows up near x1 = 0 multiplies it), the
median final |x1| (true attitude), and the ratio of each delta's variation to the first
delta's at the same sigma.

    .venv/bin/python -m benchmarks.experiments.delta_noise [--n 50] [--deltas 1e-6,1e-4,1e-2]
        [--sigmas 0,1e-4,1e-3,1e-2] [--epsilon 1e-3] [--json FILE]
"""

import argparse
import json
import sys

import numpy as np
from pendulum3d_ros.analysis.study import initial_conditions, study_scenario
from pendulum3d_ros.core.batch import simulate_batch


def numbers(text):
    return [float(v) for v in text.split(',')]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--n', type=int, default=50)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--window', type=float, default=4.0)
    parser.add_argument('--deltas', type=numbers, default=[1e-6, 1e-4, 1e-2])
    parser.add_argument('--sigmas', type=numbers, default=[0.0, 1e-4, 1e-3, 1e-2])
    parser.add_argument('--epsilon', type=float, default=1e-3,
                        help="the boundary layer of s / (|s| + epsilon) (default the paper's)")
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    p0, w0 = initial_conditions(args.n, args.seed)
    rows = []
    for sigma in args.sigmas:
        for delta in args.deltas:
            scenario = study_scenario('gptsmc', args.duration, {
                'gptsmc.delta': delta, 'gptsmc.epsilon': args.epsilon,
                'perturbation.attitude_noise': sigma,
                'perturbation.rate_noise': sigma})
            result = simulate_batch(scenario, p0, w0, record=True, lift_limit=3.0)
            u = result.series['u_applied']
            last = result.series['t'] >= args.duration - args.window
            tv = np.linalg.norm(np.diff(u[last], axis=0), axis=2).sum(axis=0) / args.window
            rows.append({'delta': delta, 'sigma': sigma,
                         'tv_per_s_median': float(np.median(tv)),
                         'final_error_median': float(np.median(
                             result.metrics['final_attitude_error'])),
                         'settling_time_s_median': float(np.nanmedian(
                             result.metrics['settling_time_s']))
                         if not np.all(np.isnan(result.metrics['settling_time_s'])) else None})
            print(f'sigma {sigma:g} delta {delta:g}: TV {rows[-1]["tv_per_s_median"]:.4g} '
                  f'N m/s, final |x1| {rows[-1]["final_error_median"]:.3g}', file=sys.stderr)
    base = {r['sigma']: r['tv_per_s_median'] for r in rows if r['delta'] == args.deltas[0]}
    print(f'| sigma [rad, rad/s] | delta | TV(u) last {args.window:g} s, median [N m/s] | '
          f'/ delta = {args.deltas[0]:g} | final ‖x1‖ median | settle median [s] |')
    print('|---|---|---|---|---|---|')
    for r in rows:
        ratio = r['tv_per_s_median'] / base[r['sigma']] if base[r['sigma']] else float('nan')
        settle = r['settling_time_s_median']
        print(f'| {r["sigma"]:g} | {r["delta"]:g} | {r["tv_per_s_median"]:.4g} | {ratio:.3f} | '
              f'{r["final_error_median"]:.2e} | '
              f'{"never" if settle is None else f"{settle:.3f}"} |')
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump({'n': args.n, 'seed': args.seed, 'duration': args.duration,
                       'epsilon': args.epsilon,
                       'window': args.window, 'rows': rows}, stream, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
