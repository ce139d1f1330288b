"""
What a node's process does around its nodes, one module per job.

`run` (the process's main: start, spin, stop, clean up), `executor` (the executor every node
spins with), `signals` (stop signals, and ending with the launcher), `stack_dumps` (every
thread's stack to the log on demand and before a bounded end), `scheduling` (SCHED_FIFO for
the loop, SCHED_IDLE for the background), `memory` (free heap pages back to the system).
"""
