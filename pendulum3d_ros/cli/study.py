"""
`pendulum3d study montecarlo | sweep | compare`: the predefined-time claim at scale.

- ``montecarlo --controller {gptsmc,gsmc,gfntsmc,all} --n N --seed S [--omega-max W]``:
  uniform attitudes on SO(3), rates uniform in [-W, W]^3, upright command, the paper's gains.
- ``sweep --param gptsmc.T --values 0.2,0.8,...``: worst and median settling per value
  against T_c and the design's bound.
- ``compare``: the laws at equal peak torque, and a Pareto figure.
- ``robustness --perturb saturation --values 20,40,66``: each law's Monte Carlo under one
  perturbation's values (``core.perturbation``), the fraction within T_c against the value.
- ``tune --controller gptsmc --settle-within 4 --saturation 60 --out tuned.yaml``: the gains
  of one law for a settling specification (`analysis.tune`), written as a params file.

Runs go to a process pool (one worker per core) unless ``--workers 1`` or
``--scheduler tcp://HOST:PORT`` (a Dask cluster) says otherwise. `pendulum3d_ros.analysis.study`
(numpy, the batch simulator) is imported when a command runs, not to build the parser.
"""

from pathlib import Path
import sys

from pendulum3d_ros.cli.options import (BAD_INPUT, bounded_int, exit_codes, exit_codes_epilog,
                                        spec_option)
from pendulum3d_ros.cli.scenario_options import parse_assignments
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.error_dynamics import DEFAULT_LIFT_LIMIT


def _write_json(path, document) -> None:
    jsonfile.write(path, document)
    print(f'written {path}', file=sys.stderr)


def _out_dir(path) -> Path:
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _runner(args):
    from pendulum3d_ros.analysis import study
    return study.Runner(workers=args.workers, scheduler=args.scheduler,
                        progress=not args.no_progress)


def _lift(args):
    return None if args.no_lift else args.lift_limit


positive_int = bounded_int(1, 2 ** 31, 'a count of at least 1')
#: `study tune`: the best gains found miss the specification on the final starts.
INFEASIBLE = (3, 'the specification is not met: the best gains found and what they miss on '
                 'stderr (and in --json); the params file is not written')


def montecarlo_command(args) -> int:
    from pendulum3d_ros.analysis import study, study_report
    result = study.montecarlo(study.controller_names(args.controller), args.n, args.seed,
                              _runner(args), omega_max=args.omega_max,
                              duration=args.duration,
                              parameters=parse_assignments(args.parameters),
                              settle_tol=args.settle_tol, lift_limit=_lift(args),
                              scenario=args.scenario)
    report = result['report']
    table = study_report.montecarlo_table(report)
    print(table)
    if args.json:
        _write_json(args.json, report)
    if args.out:
        out = _out_dir(args.out)
        (out / 'montecarlo.md').write_text(table + '\n')
        study_report.cdf_figure(result['raw'], report['T_c'], report['bound_sup_s'],
                                out / 'montecarlo_cdf.png',
                                f'settling times, n = {args.n} per law, |w0| <= '
                                f'{args.omega_max:g} rad/s, seed {args.seed}')
        print(f'table and figure written to {out}', file=sys.stderr)
    return 0


def sweep_command(args) -> int:
    from pendulum3d_ros.analysis import study, study_report
    result = study.sweep(args.param, study.parse_values(args.values), args.n, args.seed,
                         _runner(args), omega_max=args.omega_max, duration=args.duration,
                         parameters=parse_assignments(args.parameters),
                         settle_tol=args.settle_tol, lift_limit=_lift(args))
    table = study_report.sweep_table(result)
    print(table)
    if args.json:
        _write_json(args.json, result)
    if args.out:
        out = _out_dir(args.out)
        name = args.param.replace('.', '_')
        (out / f'sweep_{name}.md').write_text(table + '\n')
        study_report.sweep_figure(result, out / f'sweep_{name}.png')
        print(f'table and figure written to {out}', file=sys.stderr)
    return 0


def compare_command(args) -> int:
    from pendulum3d_ros.analysis import study, study_report
    result = study.compare(_runner(args), duration=args.duration, settle_tol=args.settle_tol,
                           pareto_points=args.pareto_points)
    table = study_report.compare_table(result)
    print(table)
    if args.json:
        _write_json(args.json, result)
    if args.out:
        out = _out_dir(args.out)
        (out / 'compare.md').write_text(table + '\n')
        study_report.pareto_figure(result, out / 'compare_pareto.png')
        print(f'table and figure written to {out}', file=sys.stderr)
    return 0


def robustness_command(args) -> int:
    from pendulum3d_ros.analysis import robustness, study, study_report
    result = robustness.robustness(study.controller_names(args.controller), args.perturb,
                                   study.parse_values(args.values), args.n, args.seed,
                                   _runner(args),
                                   omega_max=args.omega_max, duration=args.duration,
                                   parameters=parse_assignments(args.parameters),
                                   settle_tol=args.settle_tol, lift_limit=_lift(args))
    table = study_report.robustness_table(result)
    print(table)
    print(f'\nwhat kappa covers: {result["kappa_bound"]["text"]}')
    print("first value, away from the paper's setting, with < 99 % within T_c: "
          f'{robustness.thresholds(result)}')
    if args.json:
        _write_json(args.json, result)
    if args.out:
        out = _out_dir(args.out)
        (out / f'robustness-{args.perturb}.md').write_text(table + '\n')
        study_report.robustness_figure(result, out / f'robustness-{args.perturb}.png')
        print(f'table and figure written to {out}', file=sys.stderr)
    return 0


def tune_command(args) -> int:
    from pendulum3d_ros.analysis import study_report, tune
    spec = tune.Spec(controller=args.controller, scenario=args.scenario,
                     settle_within=args.settle_within, fraction=args.fraction,
                     saturation=args.saturation, tv_max=args.tv_max,
                     parameters=parse_assignments(args.parameters))
    search = tune.Search(n=args.n, search_n=args.search_n, seed=args.seed,
                         generations=args.generations, popsize=args.popsize,
                         margin=args.margin, duration=args.duration,
                         omega_max=args.omega_max, settle_tol=args.settle_tol,
                         lift_limit=_lift(args))
    result = tune.tune(spec, search, _runner(args), progress=not args.no_progress)
    print(study_report.montecarlo_table(result))
    print(f'(over T_c: settled after X = {spec.settle_within:g} s or never)')
    for label, gains in (('tuned', result['gains']), ('own gains', result['own_gains'])):
        figures = result['controllers'][f'{spec.controller} {label}']
        print(f'{label}: {figures["fraction_meeting_spec"]:.3f} meet the specification; '
              + ', '.join(f'{k} = {v:.6g}' for k, v in gains.items()))
    if args.json:
        _write_json(args.json, result)
    if not result['feasible']:
        print(f'infeasible: {result["missed"]}; best found: '
              + ', '.join(f'{k} = {v:.6g}' for k, v in result['gains'].items())
              + f'; {args.out} not written', file=sys.stderr)
        return INFEASIBLE[0]
    tune.write_params_file(args.out, result, spec, 'pendulum3d ' + ' '.join(sys.argv[1:]))
    print(f'written {args.out}', file=sys.stderr)
    return 0


def _common(parser, runs=True, out=True) -> None:
    parser.add_argument('--duration', type=float, default=10.0,
                        help='sim time per run [s] (default 10)')
    spec_option(parser, 'settle_tol')
    if runs:
        parser.add_argument('--n', type=positive_int, default=1000,
                            help='runs (initial conditions) per law or value (default 1000)')
        parser.add_argument('--seed', type=int, default=0, help='seed of the initial conditions')
        parser.add_argument('--omega-max', type=float, default=1.0,
                            help='initial body rates uniform in [-W, W]^3 rad/s (default 1)')
        spec_option(parser, 'parameters', '--set', action='append', metavar='NAME=VALUE')
        parser.add_argument('--lift-limit', type=float, default=DEFAULT_LIFT_LIMIT,
                            help='|x1| up to which x1 stays continuous through 180 degrees '
                                 f'(default {DEFAULT_LIFT_LIMIT:g})')
        parser.add_argument('--no-lift', action='store_true',
                            help='x1 as eq. (10) prints it: jumps to the shadow MRP at 180 deg')
    parser.add_argument('--json', metavar='FILE', help='write the results as JSON')
    if out:
        parser.add_argument('--out', metavar='DIR',
                            help='write the figure and Markdown table here')
    parser.add_argument('--workers', type=positive_int,
                        help='processes on this machine (default: one per core; 1: this one)')
    parser.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                        help='run on this Dask cluster instead of local processes')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')


def register(subparsers) -> None:
    parser = subparsers.add_parser('study', help='Monte Carlo, sweeps, equal-effort comparison')
    commands = parser.add_subparsers(dest='study_command', required=True)
    done = exit_codes_epilog(('0', 'results printed (and written)'), BAD_INPUT)
    mc = commands.add_parser('montecarlo', help='settling statistics over random starts',
                             **done)
    mc.add_argument('--controller', default='gptsmc',
                    choices=['gptsmc', 'gsmc', 'gfntsmc', 'all'],
                    help='the law to study, or all three (default gptsmc)')
    mc.add_argument('--scenario', default='upright',
                    help='upright, tracking or a params file: its command, plant and gains '
                    '(default upright); the starts replace its initial state')
    _common(mc)
    mc.set_defaults(func=montecarlo_command)
    sw = commands.add_parser('sweep', help="settling against one parameter's values", **done)
    sw.add_argument('--param', required=True, help='e.g. gptsmc.T, gptsmc.T_c, gptsmc.p1')
    sw.add_argument('--values', required=True, help='comma-separated, e.g. 0.2,0.8,1.6')
    _common(sw)
    sw.set_defaults(func=sweep_command)
    cp = commands.add_parser('compare', help='the laws at equal peak torque, Pareto figure',
                             **done)
    cp.add_argument('--pareto-points', type=positive_int, default=7,
                    help='gains per law in the Pareto figure (default 7)')
    _common(cp, runs=False)
    cp.set_defaults(func=compare_command)
    rb = commands.add_parser('robustness', help="each law under one perturbation's values",
                             **done)
    rb.add_argument('--controller', default='all',
                    choices=['gptsmc', 'gsmc', 'gfntsmc', 'all'],
                    help='the law to study, or all three (default all)')
    rb.add_argument('--perturb', required=True, metavar='NAME',
                    help='the perturbation.* field to sweep: saturation, mass_scale, '
                    'inertia_scale, inertia_rotation, r_cm_scale, attitude_noise, rate_noise, '
                    'delay_steps, disturbance_scale, disturbance_frequency_scale')
    rb.add_argument('--values', required=True,
                    help='comma-separated values of it, e.g. 0,20,40 (saturation, N m)')
    _common(rb)
    rb.set_defaults(func=robustness_command)
    tu = commands.add_parser('tune', help='search the gains for a settling specification',
                             formatter_class=done['formatter_class'],
                             epilog=exit_codes(('0', 'gains found, params file written'),
                                               (str(INFEASIBLE[0]), INFEASIBLE[1]), BAD_INPUT))
    tu.add_argument('--controller', required=True, choices=['gptsmc', 'gsmc', 'gfntsmc'],
                    help='the law whose gains to search')
    tu.add_argument('--scenario', default='upright',
                    help='upright, tracking or a params file (default upright)')
    tu.add_argument('--settle-within', type=float, required=True, metavar='X',
                    help='settle within X [s] (|x1| < --settle-tol from then on)')
    tu.add_argument('--fraction', type=float, default=1.0, metavar='F',
                    help='of the starts that must (default 1: every one); the search '
                    'maximizes the fraction')
    tu.add_argument('--saturation', type=float, default=0.0, metavar='U',
                    help='applied torque clipped to |u| <= U [N m] (default 0: none)')
    tu.add_argument('--tv-max', type=float, metavar='V',
                    help="bound on the torque's total variation after settling [N m]")
    tu.add_argument('--search-n', type=positive_int, default=64,
                    help='the first this many starts while searching (default 64)')
    tu.add_argument('--generations', type=positive_int, default=10,
                    help='differential evolution generations (default 10)')
    tu.add_argument('--popsize', type=positive_int, default=5,
                    help='population per gain, as scipy counts it (default 5)')
    tu.add_argument('--margin', type=float, default=1.0,
                    help='sim time past X while searching [s] (default 1)')
    tu.add_argument('--out', metavar='FILE', required=True,
                    help='the tuned params file (run/simulate --scenario FILE, ros2 '
                    '--params-file FILE)')
    _common(tu, out=False)
    tu.set_defaults(func=tune_command)
