"""
`pendulum3d bag`: inspect, export and repair a recording, with nothing but the pip install.

- ``pendulum3d bag info DIR``: files, size, times, and each topic's type, count and rate, as
  ``ros2 bag info`` shows them.
- ``pendulum3d bag export DIR --csv OUT``: one CSV per topic in OUT, flat column names.
- ``pendulum3d bag reindex DIR``: rebuild the summary and metadata.yaml of a bag whose
  recorder was killed, from every complete chunk of its file.
- ``pendulum3d bag metrics DIR [--json FILE] [--settle-tol X]``: the summary of
  ``pendulum3d simulate --json`` (same keys), from the recording alone.
- ``pendulum3d bag plot DIR... --out OUT [--format png]``: the paper's Fig. 2-5 (upright) or
  6-9 (tracking), the bags of one scenario overlaid.
- ``pendulum3d bag animate DIR... --out FILE.gif|.mp4|.png [--speed X] [--fps N]``: the
  pendulum in 3D with the command's ghost beside a running ||x1|| trace, bags side by side.
- ``pendulum3d bag play DIR [--rate R] [--clock [HZ]] [--loop] ...``: publish the recording
  back into ROS at its pace, as ``ros2 bag play`` does (`pendulum3d_ros.ros.player`).
- ``pendulum3d bag replay-controller DIR [--controller LAW] [--dds]``: the recorded states
  and commands through a controller, open loop; its torque against the recorded one, step by
  step (`pendulum3d_ros.analysis.replay`, `pendulum3d_ros.ros.dds_replay`).
- ``pendulum3d bag convert IN OUT [--topics ...] [--start S --end S] [--max-bag-size B]``:
  what ``ros2 bag convert`` is used for (`pendulum3d_ros.bag.convert`).

Every command reads any rosbag2 MCAP bag: split ones (metadata.yaml listing several files,
as ``ros2 bag record --max-bag-size`` leaves them) as one bag in log time order, bags of other
writers, and message types not installed here (decoded from the schemas the bag stores); in
memory bounded by a chunk (info: by the files' summaries; plot: by a decimation buffer).

The work is done by `pendulum3d_ros.bag`, `pendulum3d_ros.analysis` and (play, replay over
DDS) `pendulum3d_ros.ros`, each imported when the command that needs it runs: the parser needs
only the bag floor's compression names, never rclpy or matplotlib (the heaviest imports). An
error of the package's raised there reaches the dispatcher, which prints it and exits with
status 2.
"""

import argparse
import sys
import textwrap

from pendulum3d_ros.analysis.figure_style import FORMATS
from pendulum3d_ros.bag.playback_clock import CLOCK_HZ
from pendulum3d_ros.bag.writer import COMPRESSIONS
from pendulum3d_ros.cli.options import (BAD_INPUT, bounded_int, exit_codes, exit_codes_epilog,
                                        non_negative, spec_option)
from pendulum3d_ros.cli.summary_text import format_summary
from pendulum3d_ros.core.exceptions import BagError, ParameterError
from pendulum3d_ros.core.jsonfile import write as write_json


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``bag`` subcommand and its own subcommands; return the ``bag`` parser."""
    parser = subparsers.add_parser(
        'bag', help='inspect, play, convert, export or repair a recording',
        description='Inspect, play back, convert, export or repair a rosbag2-layout MCAP '
                    'recording.')
    commands = parser.add_subparsers(dest='bag_command', required=True, metavar='COMMAND')

    info = commands.add_parser(
        'info', help='topics, types, counts, rates, duration and size of a bag',
        description='Print what a bag holds, as `ros2 bag info` does.',
        **exit_codes_epilog(('0', 'printed'), BAD_INPUT))
    info.add_argument('bag', metavar='DIR', help='the bag folder (or one .mcap file)')
    info.set_defaults(func=run_info)

    export = commands.add_parser(
        'export', help='write one CSV per topic',
        description='Decode every message and write one CSV per topic (topic /a/b to '
                    'a.b.csv), columns log_time_ns, publish_time_ns and the message fields '
                    'with flat names such as header.stamp.sec or vector.x.',
        **exit_codes_epilog(('0', 'every topic written'), BAD_INPUT))
    export.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    export.add_argument('--csv', required=True, metavar='OUT',
                        help='folder to write the CSV files into (created if missing)')
    export.set_defaults(func=run_export)

    reindex = commands.add_parser(
        'reindex', help='rebuild the summary and metadata.yaml of a killed recording',
        description='Rewrite the bag file from every message of its complete chunks, with '
                    'a summary and index, and write metadata.yaml.',
        **exit_codes_epilog(('0', 'rewritten'), BAD_INPUT))
    reindex.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    reindex.set_defaults(func=run_reindex)

    metrics = commands.add_parser(
        'metrics', help='the run summary of `simulate --json`, from a recording',
        description='Compute the keys of `pendulum3d simulate --json` from a recording: x1, '
                    's and the torque from /x1, /s and /torque matched by header stamp; '
                    "scenario, controller, integrator, dt, duration and T_c from the bag's "
                    'custom_data (else: controller from /active_controller, dt from the '
                    'median stamp step, duration = steps * dt, T_c = 4 s with a note). '
                    "wall_time_s is custom_data's, else the bag's log time span.",
        **exit_codes_epilog(('0', 'summary printed'), BAD_INPUT))
    metrics.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    metrics.add_argument('--json', metavar='FILE', help='write the summary as JSON')
    spec_option(metrics, 'settle_tol', default=None, metavar='X',
                help="|x1| below which the run counts as settled (default: the bag's "
                     'custom_data settle_tol, else the run default)')
    metrics.set_defaults(func=run_metrics)

    plot = commands.add_parser(
        'plot', help="the paper's figures from one or more recordings",
        description="Draw the paper's Fig. 2-5 (upright) or Fig. 6-9 (tracking): attitude "
                    'MRP against the command, ||x1|| and ||x2|| (linear and log, T_c and '
                    'the settle tolerance marked), sliding variable, torque. Bags of one '
                    'scenario are overlaid, one colour each; files are '
                    'OUT/<scenario>_fig<N>_<what>.<format>.',
        **exit_codes_epilog(('0', 'figures written'), BAD_INPUT))
    plot.add_argument('bags', nargs='+', metavar='DIR', help='bag folders (or .mcap files)')
    plot.add_argument('--out', required=True, metavar='OUT',
                      help='folder to write the figures into (created if missing)')
    plot.add_argument('--format', default='png', choices=FORMATS,
                      help='image format (default png)')
    plot.set_defaults(func=run_plot)

    clip = commands.add_parser(
        'animate', help='a clip of the pendulum in 3D beside ||x1||, from recordings',
        description='Render the pendulum in 3D (rod, body, body axes; the command as a '
                    'translucent ghost) beside a running ||x1|| trace (log scale), one 3D view '
                    'per bag side by side over one shared trace, from the bags alone. The '
                    'format is the extension of --out: .gif (pillow), .mp4 (the ffmpeg of '
                    'imageio-ffmpeg), .png (one frame, at --at).',
        **exit_codes_epilog(('0', 'clip written'), BAD_INPUT))
    clip.add_argument('bags', nargs='+', metavar='DIR', help='bag folders (or .mcap files)')
    clip.add_argument('--out', required=True, metavar='FILE', help='FILE.gif, .mp4 or .png')
    clip.add_argument('--speed', type=float, default=1.0,
                      help='sim seconds per second of the clip (default %(default)s)')
    clip.add_argument('--fps', type=int, default=20,
                      help='frames per second (default %(default)s)')
    clip.add_argument('--at', type=float, metavar='T',
                      help='.png: the sim time of the frame [s] (default: the end)')
    clip.set_defaults(func=run_animate)
    _register_play(commands)
    _register_replay(commands)
    _register_convert(commands)
    return parser


def _register_replay(commands) -> None:
    from pendulum3d_ros.core.controllers import ControllerKind
    replay = commands.add_parser(
        'replay-controller', help='feed a recording through a controller, open loop: its '
                                  'torques against the recorded ones',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            'Feed the recorded states and attitude commands of BAG, in log-time order, '
            'through a controller and set the torque it gives at each step against the torque '
            'recorded for that step: offline through the control step the controller node '
            'runs (the default), or through a real controller node over DDS (--dds).',
            'With the recorded law (the default) the torques are equal: a regression check '
            '(--tolerance). With another law the difference is what that law would have '
            'commanded from the same states. Open loop: the plant does not respond to the '
            'replayed torques, so the states stay those the recorded law produced.',
            "The law's gains come from the scenario's params file (the bag's custom_data "
            'scenario, or --scenario) and --set; give the --set values the run had.'),
        epilog=exit_codes(('0', 'compared (within --tolerance when given)'),
                          ('1', 'a step differs by more than --tolerance'),
                          ('2', 'bad input, named: no bag at BAG, no state, command or '
                                'torque topic in it, no scenario or law known, a bad --set, '
                                'the controller node failing (--dds)')))
    replay.add_argument('bag', metavar='BAG', help='the bag folder (or one .mcap file)')
    replay.add_argument('--controller', choices=[k.value for k in ControllerKind],
                        help='the law to run (default: the recorded one)')
    replay.add_argument('--scenario', metavar='NAME',
                        help="upright | tracking | a params file (default: the bag's "
                             'custom_data scenario)')
    spec_option(replay, 'parameters', '--set', action='append', metavar='NAME=VALUE')
    replay.add_argument('--dds', action='store_true',
                        help='through a controller node over DDS instead of offline')
    replay.add_argument('--domain-id', type=int, metavar='N',
                        help='--dds: ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)')
    replay.add_argument('--every', type=int, metavar='N',
                        help='print every N-th step (default: about 20 rows)')
    replay.add_argument('--csv', metavar='FILE',
                        help='write every step: t, u replayed, u recorded, |delta u|')
    replay.add_argument('--plot', metavar='FILE',
                        help='draw u replayed against u recorded and |delta u| (.png, .pdf, '
                             '.svg)')
    replay.add_argument('--tolerance', type=non_negative(float, 'N m'), metavar='X',
                        help='exit 1 when a step differs by more than X N m')
    replay.set_defaults(func=run_replay)


def _rate(text: str) -> float:
    if text == 'max':
        return float('inf')
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is neither a number nor max') from None
    if not 0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text} is not a positive rate')
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not 0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text} is not positive')
    return value


def _register_play(commands) -> None:
    play = commands.add_parser(
        'play', help='publish a recording back into ROS, at its pace (as ros2 bag play)',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            'Publish every recorded topic of BAG with its recorded type and the QoS its '
            'publishers offered (from the bag), its messages as stored, in log-time order, at '
            'the recorded pace times --rate. A split bag, and bags written by rosbag2 or '
            'rosbags, play as one. Topics whose type is not installed here are left out and '
            'named.',
            'Space pauses and resumes when stdin is a terminal; Ctrl-C or SIGTERM stops it. '
            'The last line tells how many messages went out, how late against their '
            'deadlines (p50, p99, max), and the rate achieved.',
            'Nodes with use_sim_time follow the playback with --clock. DDS stays on loopback '
            'unless ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise; the domain is '
            'ROS_DOMAIN_ID (default 0), as for ros2.'),
        epilog=exit_codes(('0', 'played to the end, or stopped by Ctrl-C/SIGTERM (the '
                                'summary says which)'),
                          ('2', 'bad input, named: no bag at BAG, a topic it does not hold, '
                                'a bad --remap, a start past the end, no topic whose type is '
                                'installed')))
    play.add_argument('bag', metavar='BAG', help='the bag folder (or one .mcap file)')
    play.add_argument('-r', '--rate', type=_rate, default=1.0, metavar='R',
                      help='play R times as fast as recorded; max: as fast as possible '
                           '(default 1)')
    play.add_argument('--start-offset', type=non_negative(float, 'seconds'), default=0.0,
                      metavar='S', help="start S seconds after the bag's first message "
                                        '(default 0)')
    play.add_argument('--playback-duration', type=non_negative(float, 'seconds'),
                      metavar='D', help='play D seconds of bag time from the start, then stop '
                                        '(default: to the end)')
    play.add_argument('-l', '--loop', action='store_true',
                      help='play again from the start at the end, until Ctrl-C')
    play.add_argument('--topics', nargs='+', metavar='TOPIC',
                      help='play only these topics (default: every topic)')
    play.add_argument('--exclude-topics', nargs='+', metavar='TOPIC', default=[],
                      help='leave these topics out')
    play.add_argument('-m', '--remap', nargs='+', metavar='OLD:=NEW', default=[],
                      help='publish topic OLD as NEW')
    play.add_argument('--clock', type=_positive, nargs='?', const=CLOCK_HZ, metavar='HZ',
                      help=f'publish /clock with the bag time at HZ (default {CLOCK_HZ:g}) of '
                           'wall time, '
                           'for nodes with use_sim_time; the recorded /clock is left out')
    play.add_argument('-d', '--delay', type=non_negative(float, 'seconds'), default=0.0,
                      metavar='S', help='wait S seconds before playing (each loop; default 0)')
    play.add_argument('--wait-for-subscribers', action='store_true',
                      help='wait until every played topic has a subscriber before playing '
                           '(however long: Ctrl-C gives up)')
    play.add_argument('--ack-timeout', type=non_negative(float, 'seconds'), default=5.0,
                      metavar='S', help='at the end, wait up to S seconds until reliable '
                                        'subscribers have acknowledged everything (default 5; '
                                        '0: do not wait)')
    play.add_argument('--realtime-priority', type=bounded_int(0, 99, 'SCHED_FIFO priority'),
                      metavar='0-99',
                      default=0, help='play under SCHED_FIFO at this priority, on one CPU '
                      '(default 0: normal scheduling; refused without CAP_SYS_NICE, said)')
    play.add_argument('--json', metavar='FILE',
                      help='write the figures of the playback (counts, lateness, rate) as JSON')
    play.set_defaults(func=run_play)


def _paragraphs(*texts) -> str:
    """Return help paragraphs filled to 79 columns (for a RawDescriptionHelpFormatter)."""
    return '\n\n'.join(textwrap.fill(text, 79) for text in texts)


def _register_convert(commands) -> None:
    convert = commands.add_parser(
        'convert', help='copy a bag: keep or drop topics, cut a window, merge, split, '
                        'compress (as ros2 bag convert)',
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_paragraphs(
            'Write the messages of bag IN into a new rosbag2-layout bag OUT, as they are '
            'stored (bytes, log and publish times), each topic with its type, schema, offered '
            'QoS and type hash: keep or drop topics, cut a log-time window, merge a split bag '
            'into one file (the default) or split one, change the chunk compression. OUT gets '
            'metadata.yaml (version 9), as `ros2 bag record -s mcap` writes it.'),
        epilog=exit_codes(('0', 'OUT written'),
                          ('2', 'bad input, named: no bag at IN, OUT exists, a topic IN '
                                'does not hold, a window outside IN, a damaged file')))
    convert.add_argument('source', metavar='IN', help='the bag to read (folder or .mcap file; '
                         'a split bag reads as one)')
    convert.add_argument('target', metavar='OUT', help='the bag folder to create (never '
                         'overwritten)')
    convert.add_argument('--topics', nargs='+', metavar='TOPIC',
                         help='keep only these topics (default: every topic)')
    convert.add_argument('--exclude-topics', nargs='+', metavar='TOPIC', default=[],
                         help='leave these topics out')
    convert.add_argument('--start', type=non_negative(float, 'seconds after the first message'),
                         metavar='S', help='keep messages from S seconds after the '
                         "bag's first message on (default: from its first)")
    convert.add_argument('--end', type=non_negative(float, 'seconds after the first message'),
                         metavar='S', help='keep messages up to S seconds after the '
                         "bag's first message (default: to its last)")
    convert.add_argument('--compression', choices=COMPRESSIONS,
                         help="chunk compression of OUT (default: IN's: zstd if IN has "
                              'compressed chunks, else none)')
    convert.add_argument('--max-bag-size', type=non_negative(int, '0: one file'), default=0,
                         metavar='BYTES', help='split OUT into files of this size, as ros2 '
                         'bag record --max-bag-size (default 0: one file)')
    convert.add_argument('--max-bag-duration', type=non_negative(float, '0: one file'),
                         default=0.0, metavar='S', help='split OUT every S seconds of log '
                         'time (default 0: one file)')
    convert.set_defaults(func=run_convert)


def run_play(args) -> int:
    """Play ``args.bag``; print the one-line summary (and write ``args.json``)."""
    from pendulum3d_ros.ros.player import play, PlayOptions      # rclpy: only when playing
    options = PlayOptions(
        rate=args.rate, start_offset=args.start_offset,
        playback_duration=args.playback_duration, loop=args.loop, topics=args.topics,
        exclude_topics=args.exclude_topics, remaps=args.remap, clock_hz=args.clock,
        delay=args.delay, wait_for_subscribers=args.wait_for_subscribers,
        ack_timeout=args.ack_timeout, realtime_priority=args.realtime_priority)
    report = play(args.bag, options)
    print(report.line(args.rate))
    if args.json:
        try:
            write_json(args.json, report.figures())
        except ValueError as error:
            raise BagError(f'cannot write {args.json}: {error}') from None
    return 0


def _vector(v) -> str:
    return '(' + ', '.join(f'{x:+.6e}' for x in v) + ')'


def run_replay(args) -> int:
    """Replay ``args.bag`` through a controller; print the step table and the summary."""
    from pendulum3d_ros.analysis import replay
    from pendulum3d_ros.cli.scenario_options import parse_assignments
    if args.every is not None and args.every < 1:
        raise ParameterError(f'--every must be at least 1, not {args.every}')
    parameters = parse_assignments(args.parameters)
    setup = replay.replay_setup(args.bag, args.controller, parameters, args.scenario)
    law = setup.law.kind.value
    if args.dds:
        from pendulum3d_ros.ros.dds_replay import replay_over_dds
        inputs = ((name, message.data) for name, message in replay.recorded_inputs(setup))
        over_dds = replay_over_dds(setup.scenario_name, setup.scenario, parameters, inputs,
                                   domain_id=args.domain_id)
        answers = replay.Answers(torques=over_dds.torques, unanswered=over_dds.unanswered,
                                 resent_states=over_dds.resent_states)
        rejected = over_dds.report.rejected if over_dds.report else {}
        answers.refused = {k: v for k, v in rejected.items() if v}
        how = f'a controller node over DDS (log {over_dds.log})'
    else:
        answers = replay.replay_offline(setup)
        how = 'offline, the control step of the controller node'
    comparison = replay.compare(answers.torques, replay.recorded_torques(setup))
    print(f'{args.bag}: recorded law {setup.recorded_law or "unknown"}, scenario '
          f'{setup.scenario_name}; replayed with {law}, {how}. Open loop: the recorded '
          'states are fed as they were, the plant does not respond to the replayed torques.')
    rows = comparison.rows
    every = args.every or max(1, len(rows) // 20)
    worst = comparison.worst()
    print(f'{"t [s]":>9}  {"u replayed [N m]":<45}  {"u recorded [N m]":<45}  |du| [N m]')
    for index, ((ns, replayed, recorded), difference) in enumerate(
            zip(rows, comparison.differences)):
        if index % every and index != len(rows) - 1 and (worst is None or ns != worst[0]):
            continue
        print(f'{ns * 1e-9:9.3f}  {_vector(replayed):<45}  {_vector(recorded):<45}  '
              f'{difference:.3e}')
    if worst is None:
        raise BagError(f'no step of {args.bag} was answered with a recorded torque to compare')
    print(f'{len(rows)} steps compared: max |du| {worst[1]:.3e} N m at t = '
          f'{worst[0] * 1e-9:.3f} s, rms {comparison.rms():.3e} N m; '
          f'{comparison.recorded_only} recorded torques not replayed, '
          f'{comparison.replayed_only} replayed without a recorded one')
    notes = []
    if answers.resent_states:
        notes.append(f'{answers.resent_states} re-sent states (answered as before)')
    if answers.refused:
        notes.append('refused: ' + ', '.join(f'{k} {v}' for k, v in answers.refused.items()))
    if answers.lost_commands or answers.unanswered:
        notes.append(f'{answers.lost_commands} states answered with a later command, '
                     f'{answers.unanswered} not answered')
    for note in notes:
        print(f'pendulum3d bag replay-controller: {note}', file=sys.stderr)
    if args.csv:
        print(f'every step in {replay.write_csv(args.csv, comparison)}', file=sys.stderr)
    if args.plot:
        where = 'DDS' if args.dds else 'offline'
        path = replay.plot(args.plot, comparison, f'{law} replayed ({where})',
                           f'{setup.recorded_law or "recorded"} recorded',
                           f'{setup.scenario_name}: {law} replayed on the recorded states '
                           '(open loop)')
        print(f'figure in {path}', file=sys.stderr)
    if args.tolerance is not None and worst[1] > args.tolerance:
        print(f'pendulum3d bag replay-controller: max |du| {worst[1]:.3e} N m is above the '
              f'tolerance {args.tolerance:g} N m', file=sys.stderr)
        return 1
    return 0


def run_convert(args) -> int:
    """Convert ``args.source`` into ``args.target``; print what the new bag holds."""
    from pendulum3d_ros import bag
    metadata = bag.convert_bag(
        args.source, args.target, topics=args.topics, exclude_topics=args.exclude_topics,
        start=args.start, end=args.end, compression=args.compression,
        max_bag_size=args.max_bag_size, max_bag_duration=args.max_bag_duration)
    files = metadata['relative_file_paths']
    print(f'wrote {args.target}: {metadata["message_count"]} messages on '
          f'{len(metadata["topics_with_message_count"])} topics in {len(files)} '
          f'file{"s" if len(files) != 1 else ""}')
    return 0


def run_info(args) -> int:
    """Print `bag.info` of ``args.bag``."""
    from pendulum3d_ros import bag
    print(bag.info(args.bag), end='')
    return 0


def run_export(args) -> int:
    """Export ``args.bag`` to CSV files in ``args.csv``; print each file written."""
    from pendulum3d_ros import bag
    for path in bag.export_csv(args.bag, args.csv):
        print(path)
    return 0


def run_reindex(args) -> int:
    """Reindex ``args.bag``; print what the rebuilt bag holds."""
    from pendulum3d_ros import bag
    metadata = bag.reindex(args.bag)
    topics = metadata['topics_with_message_count']
    print(f'reindexed {args.bag}: {metadata["message_count"]} messages on '
          f'{len(topics)} topics')
    return 0


def run_metrics(args) -> int:
    """Print the summary of ``args.bag``; write it to ``args.json`` when given."""
    from pendulum3d_ros.analysis.metrics import bag_metrics
    summary = bag_metrics(args.bag, settle_tol=args.settle_tol)
    shown = dict(summary)
    for key in ('dt', 'wall_time_s'):
        if shown[key] is None:
            shown[key] = float('nan')
    shown['scenario'] = shown['scenario'] or '(scenario unknown)'
    shown['integrator'] = shown['integrator'] or 'integrator unknown'
    print(format_summary(shown))
    if args.json:
        try:
            write_json(args.json, summary)
        except ValueError as error:
            raise BagError(f'cannot write {args.json}: {error}') from None
        print(f'summary written to {args.json}', file=sys.stderr)
    return 0


def run_plot(args) -> int:
    """Draw the figures of ``args.bags`` into ``args.out``; print each file written."""
    from pendulum3d_ros.analysis.figures import plot_bags
    for path in plot_bags(args.bags, args.out, args.format):
        print(path)
    return 0


def run_animate(args) -> int:
    """Render ``args.bags`` into ``args.out``; print its path."""
    from pendulum3d_ros.analysis.animate import animate
    print(animate(args.bags, args.out, speed=args.speed, fps=args.fps, at=args.at))
    return 0
