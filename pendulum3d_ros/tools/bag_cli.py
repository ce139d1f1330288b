"""
`pendulum3d bag`: inspect, export and repair a recording, with nothing but the pip install.

- ``pendulum3d bag info DIR``: files, size, times, and each topic's type, count and rate, as
  ``ros2 bag info`` shows them.
- ``pendulum3d bag export DIR --csv OUT``: one CSV per topic in OUT, flat column names.
- ``pendulum3d bag reindex DIR``: rebuild the summary and metadata.yaml of a bag whose
  recorder was killed, from every complete chunk of its file.

The work is done by `pendulum3d_ros.tools.bag`; a `BagError` raised there reaches the
dispatcher, which prints it and exits with status 2.
"""

import argparse

from pendulum3d_ros.tools import bag


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``bag`` subcommand and its own subcommands; return the ``bag`` parser."""
    parser = subparsers.add_parser(
        'bag', help='inspect, export or repair a recording',
        description='Inspect, export or repair a rosbag2-layout MCAP recording.')
    commands = parser.add_subparsers(dest='bag_command', required=True, metavar='COMMAND')

    info = commands.add_parser(
        'info', help='topics, types, counts, rates, duration and size of a bag',
        description='Print what a bag holds, as `ros2 bag info` does.')
    info.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    info.set_defaults(func=run_info)

    export = commands.add_parser(
        'export', help='write one CSV per topic',
        description='Decode every message and write one CSV per topic (topic /a/b to '
                    'a.b.csv), columns log_time_ns, publish_time_ns and the message fields '
                    'with flat names such as header.stamp.sec or vector.x.')
    export.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    export.add_argument('--csv', required=True, metavar='OUT',
                        help='folder to write the CSV files into (created if missing)')
    export.set_defaults(func=run_export)

    reindex = commands.add_parser(
        'reindex', help='rebuild the summary and metadata.yaml of a killed recording',
        description='Rewrite the bag file from every message of its complete chunks, with '
                    'a summary and index, and write metadata.yaml.')
    reindex.add_argument('bag', metavar='DIR', help='the bag folder (or its .mcap file)')
    reindex.set_defaults(func=run_reindex)
    return parser


def run_info(args) -> int:
    """Print `bag.info` of ``args.bag``."""
    print(bag.info(args.bag), end='')
    return 0


def run_export(args) -> int:
    """Export ``args.bag`` to CSV files in ``args.csv``; print each file written."""
    for path in bag.export_csv(args.bag, args.csv):
        print(path)
    return 0


def run_reindex(args) -> int:
    """Reindex ``args.bag``; print what the rebuilt bag holds."""
    metadata = bag.reindex(args.bag)
    topics = metadata['topics_with_message_count']
    print(f'reindexed {args.bag}: {metadata["message_count"]} messages on '
          f'{len(topics)} topics')
    return 0
