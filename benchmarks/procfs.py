"""What /proc tells of a running set: its processes and their resident memory."""

from pathlib import Path

from pendulum3d_ros.ros.processes import node_pids


def rss_kib(pid: int) -> int:
    """Return the resident set of process `pid` [KiB], 0 once it is gone."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return 0
    for line in status.splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    return 0


def processes(launcher: int, logs: str) -> dict:
    """Return {name: pid} of the launcher and the nodes it started (`processes.node_pids`)."""
    return {'run + monitor': launcher, **node_pids(logs)}
