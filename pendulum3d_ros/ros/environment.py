"""Environment for anything that starts a node: loopback DDS, the domain, the executables."""

import fcntl
import os
from pathlib import Path
import sys
import sysconfig

from pendulum3d_ros import ROS_DISTRO
from pendulum3d_ros.core.exceptions import Pendulum3dError

PACKAGE = 'pendulum3d_ros'
# The Fast DDS profile that keeps every socket on 127.0.0.1 (and shared memory).
LOOPBACK_PROFILE = Path(__file__).with_name('loopback_profile.xml')
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
FAST_DDS_RMWS = ('', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')
SHARED_MEMORY = Path('/dev/shm')
# The SCHED_FIFO priority of plant and controller with `--realtime-priority` (off by default,
# see the README's Speed, whose real-time figures use it): below the kernel's threads (50).
REALTIME_PRIORITY = 10
#: Seconds to wait for a node's parameter service to appear and answer.
DEFAULT_TIMEOUT = 5.0


def confine_to_loopback(env: dict) -> None:
    """
    Give LOCALHOST discovery in `env` its full meaning with Fast DDS: no socket off loopback.

    With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps (participant.cpp) adds a UDPv4
    transport of its own without an interface whitelist, whose sockets bind 0.0.0.0 and every
    interface, whatever profile is loaded. So the package loads its loopback profile instead
    (LOOPBACK_PROFILE: shared memory, UDPv4 whitelisted to 127.0.0.1, unicast discovery on
    127.0.0.1) and sets the range to SYSTEM_DEFAULT, the value with which the rmw leaves the
    participant as the profile made it. Nothing changes if the environment chose another
    range (SUBNET: the multi-host opt-out), its own Fast DDS profile, or another rmw.
    """
    ours = env.get('FASTRTPS_DEFAULT_PROFILES_FILE') == str(LOOPBACK_PROFILE)
    if (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST'
            or (not ours and any(env.get(name) for name in PROFILE_VARIABLES))
            or env.get('RMW_IMPLEMENTATION', '') not in FAST_DDS_RMWS):
        return
    if not LOOPBACK_PROFILE.is_file():
        raise Pendulum3dError(f'the loopback DDS profile {LOOPBACK_PROFILE} is missing: '
                              'reinstall pendulum3d_ros')
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(LOOPBACK_PROFILE)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'


def free_reader_memory(env: dict) -> None:
    """
    Let Fast DDS free a reader's samples once taken (the loopback profile's DYNAMIC readers).

    rmw_fastrtps otherwise preallocates each reader's history and grows it in place: a reader
    that lags (the recorder starved by the load) keeps the memory of its longest backlog until
    the process ends, even with malloc_trim (doc/decisions/0012).
    RMW_FASTRTPS_USE_QOS_FROM_XML=1 makes the rmw take the history memory policies, the publish
    mode and data sharing from the profile, which gives them the rmw's own values but for the
    readers; only with the package's profile loaded.
    `benchmarks/memory/recorder.py` measures it, with `node_process.memory.return_free_memory`.
    """
    if env.get('FASTRTPS_DEFAULT_PROFILES_FILE') == str(LOOPBACK_PROFILE):
        env['RMW_FASTRTPS_USE_QOS_FROM_XML'] = '1'


def discovery(env=None) -> str:
    """Describe the discovery `env` (default os.environ) gives a node, for messages."""
    env = os.environ if env is None else env
    if env.get('FASTRTPS_DEFAULT_PROFILES_FILE') == str(LOOPBACK_PROFILE):
        return "discovery on loopback (the package's Fast DDS profile)"
    return 'ROS_AUTOMATIC_DISCOVERY_RANGE=' + env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'unset')


def ros_environment(domain_id=None, base=None) -> dict:
    """
    Return a copy of `base` (default os.environ) ready for starting nodes.

    Discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, enforced by the
    package's Fast DDS profile: `confine_to_loopback`) unless the caller's environment chose
    a range. The domain is ROS's: `domain_id` if given, else the caller's
    ROS_DOMAIN_ID, else 0, so that `pendulum3d param` or `ros2 param` in a second terminal
    finds a running set. On the pip path AMENT_PREFIX_PATH is pointed at the virtual
    environment, where the wheels put share/<pkg>/msg/, and ROS_DISTRO is set as a sourced
    setup.bash sets it.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    confine_to_loopback(env)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    elif not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = '0'
    if not env.get('AMENT_PREFIX_PATH'):
        env['AMENT_PREFIX_PATH'] = sys.prefix
    if not env.get('ROS_DISTRO'):
        env['ROS_DISTRO'] = ROS_DISTRO
    return env


def apply_to_this_process(domain_id=None) -> int:
    """Make this process's own environment node-ready (see `ros_environment`); the domain."""
    os.environ.update(ros_environment(domain_id))
    return int(os.environ['ROS_DOMAIN_ID'])


def executable(node: str) -> Path:
    """
    Return the installed executable of `node`, where `ros2 run pendulum3d_ros NODE` finds it.

    That is ``lib/pendulum3d_ros/NODE`` under the package's prefix: the colcon install
    folder's on a Jazzy install (ament index), the virtual environment's on the pip path
    (`make setup`); after a plain `pip install`, the environment's scripts folder (bin/).
    """
    prefixes = []
    try:
        from ament_index_python.packages import get_package_prefix
        prefixes.append(Path(get_package_prefix(PACKAGE)))
    except (ImportError, LookupError, ValueError, OSError):
        pass
    prefixes.append(Path(sys.prefix))
    folders = [prefix / 'lib' / PACKAGE for prefix in prefixes]
    folders.append(Path(sysconfig.get_path('scripts')))
    for folder in folders:
        path = folder / node
        if os.access(path, os.X_OK):
            return path
    raise Pendulum3dError(
        f'no {node} executable in ' + ' or '.join(map(str, folders))
        + ' (run `make setup`, `pip install .`, or `colcon build` and source '
        'install/setup.bash)')


def remove_stale_shared_memory(folder: Path = SHARED_MEMORY) -> int:
    """
    Remove the Fast DDS shared-memory files of processes that ended; return how many.

    A Fast DDS segment or port (``fastrtps_*``, ``fastdds_*``) has a lock file (``*_el``,
    ``*_sl``) that its owner holds locked while it lives; a killed node leaves both behind.
    As ``fastdds shm clean`` does (no wheel has it), a lock nobody holds marks the segment,
    its lock and its mutex (``sem.*_mutex``) as stale.
    """
    removed = 0
    for lock in sorted(folder.glob('fast*_[es]l')):
        if not lock.name.startswith(('fastrtps_', 'fastdds_')):
            continue
        try:
            with open(lock, 'ab') as handle:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue        # held: its owner lives
        base = lock.name[:-3]
        for name in (base, lock.name, f'sem.{base}_mutex'):
            try:
                (folder / name).unlink()
                removed += 1
            except FileNotFoundError:
                pass
    return removed
