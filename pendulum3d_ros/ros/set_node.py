"""The base of every node of the set: a completion future, scheduling wishes, a final report."""

from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.ros.node_process.executor import spin_until_done
from rclpy.task import Future


class SetNode:
    """What every node of the set shares: `done`, scheduling wishes, `spin`, its final report."""

    realtime_priority = 0       # SCHED_FIFO priority the node asks for its process (0: none)
    background = False          # True: its process runs under SCHED_IDLE (run_in_background)

    def init_done(self) -> None:
        self.done = Future()

    def spin(self, executor) -> None:
        """Run callbacks until done; a node with a loop of its own (real time) overrides it."""
        spin_until_done(executor, self.done)

    def final_report(self):
        """Return what the node counted (rejections, ...): its final report's record."""
        return {}

    def close(self) -> None:
        """Log the final report once (`final report: {JSON}`, read by `pendulum3d run`)."""
        if not getattr(self, '_final_report_logged', False):
            self._final_report_logged = True
            self.get_logger().info('final report: ' + jsonfile.compact(self.final_report()))
