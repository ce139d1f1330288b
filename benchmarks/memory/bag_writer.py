"""
The recorder's bag writer alone: how its Python heap grows with the steps it writes.

Feeds a `BagWriter` the loop's five per-step topics (state, command, torque, x1, s) at their
sizes, one message each per step, and prints the heap growth (tracemalloc) per 1000 steps over
the second half of the run (from a closed chunk to a closed chunk), with the files whose
allocations grew most. At 1 kHz, 60 000 steps
are a minute of a recording.

    .venv/bin/python -m benchmarks.memory.bag_writer [--steps 40000]
"""

import argparse
from pathlib import Path
import sys
import tempfile
import tracemalloc

from pendulum3d_ros.bag.writer import BagWriter

# Topic -> (type, CDR size in bytes of the loop's messages).
PER_STEP = {'/state': ('nav_msgs/msg/Odometry', 720),
            '/command': ('trajectory_msgs/msg/MultiDOFJointTrajectory', 260),
            '/torque': ('geometry_msgs/msg/WrenchStamped', 100),
            '/x1': ('geometry_msgs/msg/Vector3Stamped', 60),
            '/s': ('geometry_msgs/msg/Vector3Stamped', 60)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=40000)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='bag-memory-') as tmp:
        with BagWriter(Path(tmp, 'bag')) as bag:
            for topic, (type_name, _) in PER_STEP.items():
                bag.add_topic(topic, type_name)
            payloads = {topic: b'\0' * size for topic, (_, size) in PER_STEP.items()}
            tracemalloc.start(6)
            half = args.steps // 2
            for k in range(args.steps):
                if k == half:
                    bag.flush()       # measured between closed chunks: no open chunk's buffer
                    before, start = tracemalloc.take_snapshot(), tracemalloc.get_traced_memory()[0]
                for topic, data in payloads.items():
                    bag.write(topic, data, k * 1_000_000)
            bag.flush()
            grown = tracemalloc.get_traced_memory()[0] - start
            top = tracemalloc.take_snapshot().compare_to(before, 'filename')[:5]
    per_1000 = grown / (args.steps - half) * 1000 / 1024
    print(f'heap growth: {per_1000:.1f} KiB per 1000 steps ({per_1000 * 60 / 1024:.2f} MiB per '
          'minute at 1 kHz)')
    for stat in top:
        print(f'  {stat.size_diff / 1024:8.1f} KiB  {stat.traceback[0].filename}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
