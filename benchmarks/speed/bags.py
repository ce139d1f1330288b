"""
Reading bags at scale: peak RSS and messages per second of `pendulum3d bag` against rosbags.

``python -m benchmarks.speed.bags [--messages 10000000] [--dir DIR] [--max-bag-size BYTES]``

Writes a synthetic recording with `BagWriter` (a 1 kHz run: per control step /x1, /x2, /s,
/attitude_mrp, /command_mrp, /error_norm as Vector3Stamped, /torque as WrenchStamped and
/clock; split into files of ``--max-bag-size``, as ``ros2 bag record --max-bag-size`` does),
then times each of ``bag info``, ``bag metrics``, reading every message, ``bag export --csv``
and ``bag reindex`` in a process of its own (so that each peak RSS is its own), and beside
each, in the same run, rosbags doing the same reading of the same bag:

- info: rosbags' Reader opening the bag (metadata.yaml, each file's summary) and its counts;
- metrics: rosbags reading the messages of the topics metrics reads (x1, s, torque);
- read: rosbags reading every message (raw bytes);
- export: rosbags reading and deserializing every message (its type store, from the bag's
  schemas) -- the decoding export does, without the CSV;
- reindex: rosbags reading every message and writing it again with its rosbag2 writer.

Messages per second are the bag's messages over the wall time of the operation (for metrics
and its rosbags side, the messages of the topics read). Before timing, a few messages are
decoded by mcap_ros2 and rosbags and compared, and metrics' step count is checked, so what is
timed is known to be right. Nothing is asserted on time.
"""

import argparse
import json
import os
from pathlib import Path
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import time

VECTOR = 'geometry_msgs/msg/Vector3Stamped'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
CLOCK = 'rosgraph_msgs/msg/Clock'
STRING = 'std_msgs/msg/String'
VECTOR_TOPICS = ('/x1', '/x2', '/s', '/attitude_mrp', '/command_mrp', '/error_norm')
PER_STEP = len(VECTOR_TOPICS) + 2
START_NS = 1_700_000_000_000_000_000
DT_NS = 1_000_000


def _header(ns: int) -> bytes:
    sec, nanosec = divmod(ns, 1_000_000_000)
    # CDR little endian, stamp, frame_id 'body' (length 5 with NUL), padding to 8 (from the
    # body, which starts after the 4-byte encapsulation header).
    return (b'\x00\x01\x00\x00' + struct.pack('<iII', sec, nanosec, 5) + b'body\x00'
            + b'\x00' * 7)


def write_bag(path: Path, messages: int, max_bag_size: int) -> float:
    """Write the synthetic run; return its messages per second."""
    from pendulum3d_ros import bag

    steps = -(-messages // PER_STEP)
    started = time.perf_counter()
    pack3 = struct.Struct('<ddd').pack
    with bag.BagWriter(path, flush_period=None, max_bag_size=max_bag_size,
                       custom_data={'scenario': 'upright', 'controller': 'gptsmc',
                                    'dt': '0.001', 'T_c': '4.0'}) as writer:
        for topic in VECTOR_TOPICS:
            writer.add_topic(topic, VECTOR)
        writer.add_topic('/torque', WRENCH)
        writer.add_topic('/clock', CLOCK)
        writer.add_topic('/active_controller', STRING)
        writer.write('/active_controller', b'\x00\x01\x00\x00\x07\x00\x00\x00gptsmc\x00',
                     START_NS)
        decay = 1.0
        for k in range(steps):
            ns = k * DT_NS
            log = START_NS + ns
            head = _header(ns)
            decay *= 0.9995
            x1 = (0.3 * decay, -0.2 * decay, 0.1 * decay * ((k % 7) - 3) / 3)
            writer.write('/clock', struct.pack('<4siI', b'\x00\x01\x00\x00', *divmod(
                ns, 1_000_000_000)), log, ns)
            for number, topic in enumerate(VECTOR_TOPICS):
                values = x1 if number == 0 else (x1[0] * number, 1e-3 * (k % 11), -0.5)
                writer.write(topic, head + pack3(*values), log + 1 + number, ns)
            writer.write('/torque', head + pack3(0.0, 0.0, -1.0) + pack3(
                10.0 * decay, -5.0 * decay, (k % 13) * 0.1), log + 8, ns)
    return (steps * PER_STEP + 1) / (time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# What each child process does: returns the number of messages it handled.


def _ours_info(bag_dir, out):
    from pendulum3d_ros import bag
    summary = bag.summarize(bag_dir)
    bag.info(bag_dir)
    return summary.message_count


def _rosbags_info(bag_dir, out):
    from rosbags.rosbag2 import Reader
    with Reader(bag_dir) as reader:
        counts = sum(c.msgcount for c in reader.connections)
        _ = reader.duration, reader.start_time, reader.end_time
    return counts


def _ours_metrics(bag_dir, out):
    from pendulum3d_ros import bag
    from pendulum3d_ros.analysis.metrics import bag_metrics
    summary = bag_metrics(bag_dir, note=lambda _: None)
    out['steps'] = summary['steps']
    topics = {t.name: t.message_count for t in bag.summarize(bag_dir).topics}
    return sum(topics[t] for t in ('/x1', '/s', '/torque', '/active_controller'))


def _rosbags_metrics(bag_dir, out):
    from rosbags.rosbag2 import Reader
    count = 0
    with Reader(bag_dir) as reader:
        wanted = [c for c in reader.connections
                  if c.topic in ('/x1', '/s', '/torque', '/active_controller')]
        for _ in reader.messages(connections=wanted):
            count += 1
    return count


def _ours_read(bag_dir, out):
    from pendulum3d_ros import bag
    count = 0
    for _ in bag.read_messages(bag_dir):
        count += 1
    return count


def _rosbags_read(bag_dir, out):
    from rosbags.rosbag2 import Reader
    count = 0
    with Reader(bag_dir) as reader:
        for _ in reader.messages():
            count += 1
    return count


def _ours_export(bag_dir, out):
    from pendulum3d_ros import bag
    target = Path(out['scratch']) / 'csv'
    bag.export_csv(bag_dir, target)
    shutil.rmtree(target)
    return _bag_count(bag_dir)


def _rosbags_export(bag_dir, out):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.EMPTY)
    count = 0
    with Reader(bag_dir) as reader:
        for connection in reader.connections:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        for connection, _, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            count += 1
    return count


def _ours_reindex(bag_dir, out):
    from pendulum3d_ros import bag
    return bag.reindex(bag_dir)['message_count']


def _rosbags_reindex(bag_dir, out):
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    target = Path(out['scratch']) / 'rosbags_copy'
    count = 0
    with Reader(bag_dir) as reader, Writer(target, version=9,
                                           storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for connection in reader.connections:
            if connection.topic not in connections:
                connections[connection.topic] = writer.add_connection(
                    connection.topic, connection.msgtype, msgdef=connection.msgdef.data,
                    rihs01=connection.digest)
        for connection, timestamp, raw in reader.messages():
            writer.write(connections[connection.topic], timestamp, raw)
            count += 1
    shutil.rmtree(target)
    return count


def _idle(bag_dir, out):
    import pendulum3d_ros.analysis.metrics  # noqa: F401 (what every child imports)
    import rosbags.rosbag2  # noqa: F401
    import rosbags.typesys  # noqa: F401
    return 0


def _bag_count(bag_dir) -> int:
    from pendulum3d_ros import bag
    return bag.summarize(bag_dir).message_count


CHILDREN = {
    'idle': _idle,
    'info': _ours_info, 'rosbags-info': _rosbags_info,
    'metrics': _ours_metrics, 'rosbags-metrics': _rosbags_metrics,
    'read': _ours_read, 'rosbags-read': _rosbags_read,
    'export': _ours_export, 'rosbags-export': _rosbags_export,
    'reindex': _ours_reindex, 'rosbags-reindex': _rosbags_reindex,
}


def child(name: str, bag_dir: str, scratch: str) -> None:
    out = {'scratch': scratch}
    _idle(bag_dir, out)             # the imports, not timed (the same for both sides)
    started = time.perf_counter()
    count = CHILDREN[name](bag_dir, out)
    seconds = time.perf_counter() - started
    out.pop('scratch')
    out.update(messages=count, seconds=seconds,
               peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    print(json.dumps(out))


def run_child(name: str, bag_dir: Path, scratch: Path) -> dict:
    completed = subprocess.run([sys.executable, '-m', __spec__.name, '--child', name,
                                str(bag_dir), str(scratch)], capture_output=True, text=True)
    if completed.returncode != 0:
        raise SystemExit(f'{name} failed:\n{completed.stderr}')
    return json.loads(completed.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------------


def check(bag_dir: Path) -> None:
    """Decode a few messages with mcap_ros2 (ours) and rosbags: the same fields."""
    from pendulum3d_ros import bag
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    ours = []
    for message in bag.read_messages(bag_dir):
        ours.append(bag.flatten(bag.decode_message(message)))
        if len(ours) == 40:
            break
    store = get_typestore(Stores.EMPTY)
    theirs = []
    with Reader(bag_dir) as reader:
        for connection in reader.connections:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        for connection, _, raw in reader.messages():
            theirs.append(bag.flatten(store.deserialize_cdr(raw, connection.msgtype)))
            if len(theirs) == 40:
                break
    if ours != theirs:
        raise SystemExit('mcap_ros2 and rosbags decode the synthetic bag differently')
    from pendulum3d_ros.analysis.recording import stamped_vector
    for message in bag.read_messages(bag_dir, topics=['/x1', '/torque']):
        flat = bag.flatten(bag.decode_message(message))
        prefix = 'wrench.torque' if message.topic == '/torque' else 'vector'
        expected = tuple(flat[f'{prefix}.{c}'] for c in 'xyz')
        if stamped_vector(message.type_name, message.data)[1] != expected or not (
                0.0 < abs(expected[0]) < 100.0):
            raise SystemExit(f'{message.topic}: the stamp peek reads other numbers than the '
                             'decoder')
        if message.log_time > START_NS + 5 * DT_NS:
            break


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--messages', type=int, default=10_000_000)
    parser.add_argument('--max-bag-size', type=int, default=256 * 1024 * 1024,
                        help='split the synthetic bag into files of this many bytes')
    parser.add_argument('--dir', help='folder for the bag and scratch (default: a new temp '
                        'folder, removed at the end)')
    parser.add_argument('--only', nargs='*', default=None, help='operations to time')
    parser.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(*args.child)
        return 0
    root = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix='pendulum3d-bench-'))
    root.mkdir(parents=True, exist_ok=True)
    bag_dir, scratch = root / 'synthetic', root / 'scratch'
    scratch.mkdir(exist_ok=True)
    try:
        print(f'writing {args.messages} messages into {bag_dir} ...', flush=True)
        rate = write_bag(bag_dir, args.messages, args.max_bag_size)
        files = sorted(bag_dir.glob('*.mcap'))
        size = sum(f.stat().st_size for f in files)
        print(f'wrote {size / 2**20:.0f} MiB in {len(files)} files at {rate:,.0f} msg/s '
              '(BagWriter)', flush=True)
        check(bag_dir)
        idle = run_child('idle', bag_dir, scratch)
        print(f'a process that only imports: peak RSS {idle["peak_rss_mib"]:.0f} MiB')
        print(f'{"operation":<10} {"msgs":>11} {"ours msg/s":>12} {"RSS MiB":>8} '
              f'{"rosbags msg/s":>14} {"RSS MiB":>8} {"ours/rosbags":>13}')
        for name in args.only or ('info', 'metrics', 'read', 'export', 'reindex'):
            ours = run_child(name, bag_dir, scratch)
            theirs = run_child(f'rosbags-{name}', bag_dir, scratch)
            if ours['messages'] != theirs['messages']:
                raise SystemExit(f'{name}: {ours["messages"]} messages, rosbags '
                                 f'{theirs["messages"]}')
            if name == 'metrics' and ours['steps'] != -(-args.messages // PER_STEP):
                raise SystemExit(f'metrics counted {ours["steps"]} steps')
            ours_rate = ours['messages'] / ours['seconds']
            theirs_rate = theirs['messages'] / theirs['seconds']
            print(f'{name:<10} {ours["messages"]:>11} {ours_rate:>12,.0f} '
                  f'{ours["peak_rss_mib"]:>8.0f} {theirs_rate:>14,.0f} '
                  f'{theirs["peak_rss_mib"]:>8.0f} {ours_rate / theirs_rate:>13.2f}',
                  flush=True)
    finally:
        if not args.dir:
            shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == '__main__':
    os.environ.setdefault('MPLBACKEND', 'Agg')
    sys.exit(main())
