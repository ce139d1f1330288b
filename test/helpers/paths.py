"""Where the tests find the checkout and the shared fixtures."""

from pathlib import Path

#: The checkout's root (test/helpers/paths.py is two folders below it).
REPO = Path(__file__).resolve().parents[2]
#: Bags recorded by `ros2 bag record`, shared by the checkouts beside this one.
FIXTURES = REPO.parent / 'shared' / 'fixtures' / 'rosbag2'
