"""The scheduling of a node's process: SCHED_FIFO for the loop, SCHED_IDLE for the background."""

import os


def run_at_realtime_priority(priority: int, logger) -> None:
    """
    Put every thread of this process under SCHED_FIFO at `priority`, all on one CPU.

    Every thread, not only the caller: Fast DDS receives on threads of its own, started with
    the participant, which wake the executor; with the main thread alone under SCHED_FIFO the
    loop still lost its core to the recorder. One CPU, the last this process may use, the same
    for plant and controller: on two cores, the two of them under SCHED_FIFO on both cores once
    spun inside `publish` waiting for readers they kept from running (the machine livelocked,
    latency 100 ms); confined to one CPU they can never take every core. Refused (no
    CAP_SYS_NICE, RLIMIT_RTPRIO 0): said, and the process runs on at normal scheduling.
    """
    cpu = max(os.sched_getaffinity(0))
    try:
        threads = _schedule_threads(os.SCHED_FIFO, priority, cpu)
    except (OSError, AttributeError) as error:
        logger.warning(f'SCHED_FIFO priority {priority} refused ({error}): running at normal '
                       'priority, other work on this machine can delay the loop')
        return
    logger.info(f'running SCHED_FIFO at priority {priority} on CPU {cpu} ({threads} threads)')


def run_in_background(logger) -> None:
    """
    Put every thread of this process under SCHED_IDLE: it runs on CPU time nothing else wants.

    Its wake-ups then no longer preempt the loop's processes on a busy core: for a node off the
    loop's critical path that may lose what it has no time for (the viz: newest-only, best
    effort). Any process may lower its own scheduling; refused all the same (a kernel without
    SCHED_IDLE), it says so and runs on at normal scheduling.
    """
    try:
        threads = _schedule_threads(os.SCHED_IDLE, 0)
    except (OSError, AttributeError) as error:
        logger.warning(f'SCHED_IDLE refused ({error}): running at normal scheduling')
        return
    logger.info(f'running SCHED_IDLE ({threads} threads): only on otherwise idle CPU time')


def normal_scheduling(pid: int) -> bool:
    """
    Put every thread of process `pid` back under SCHED_OTHER; return False if refused.

    For a background node asked to stop on a busy machine: under SCHED_IDLE it may get no CPU
    time to run its shutdown. Leaving SCHED_IDLE needs CAP_SYS_NICE or an RLIMIT_NICE of 20
    (sched(7)); without either the node stays where it is.
    """
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        return False
    return True


def _schedule_threads(policy: int, priority: int, cpu: int = None) -> int:
    """Put every thread of this process under `policy` (on `cpu`), all or none; return how many."""
    threads = [int(tid) for tid in os.listdir('/proc/self/task')]
    try:
        for tid in threads:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
            if cpu is not None:
                os.sched_setaffinity(tid, {cpu})
    except (OSError, AttributeError):
        for tid in threads:                  # all or nothing: no thread left half-way
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        raise
    return len(threads)


def scheduling() -> str:
    """Return this thread's scheduling, e.g. 'SCHED_FIFO 10 on CPU 1' or 'SCHED_OTHER 0'."""
    policy = os.sched_getscheduler(0)
    names = {getattr(os, n): n for n in ('SCHED_OTHER', 'SCHED_FIFO', 'SCHED_RR', 'SCHED_BATCH',
                                         'SCHED_IDLE') if hasattr(os, n)}
    text = f'{names.get(policy, policy)} {os.sched_getparam(0).sched_priority}'
    cpus = os.sched_getaffinity(0)
    return text + (f' on CPU {min(cpus)}' if len(cpus) == 1 else '')
