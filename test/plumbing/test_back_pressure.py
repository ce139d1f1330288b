"""The lockstep back-pressure rule (`plumbing.back_pressure`), without DDS."""

from pendulum3d_ros.plumbing.back_pressure import newest_common_ns, ProgressWindow

MS = 1_000_000


def test_no_listener_allows_every_step():
    window = ProgressWindow(500 * MS)
    assert window.allows(10 ** 12)
    assert window.slowest() is None


def test_the_slowest_listener_bounds_the_lead():
    window = ProgressWindow(500 * MS)
    window.report('/recorder', 1000 * MS)
    window.report('/monitor', 200 * MS)
    assert window.allows(700 * MS)            # 500 ms ahead of the monitor: the edge
    assert not window.allows(701 * MS)
    assert window.slowest() == ('/monitor', 200 * MS)
    window.report('/monitor', 900 * MS)
    assert window.allows(1400 * MS) and not window.allows(1401 * MS)   # now the recorder's


def test_nothing_taken_yet_allows_the_first_window():
    """A listener reports -1 ns before it holds a step: steps 0 .. window - 1 ns may run."""
    window = ProgressWindow(500 * MS)
    window.report('/recorder', -1)
    assert window.allows(0) and window.allows(499 * MS)
    assert not window.allows(500 * MS)


def test_progress_never_goes_back():
    window = ProgressWindow(10 * MS)
    window.report('/recorder', 50 * MS)
    window.report('/recorder', 20 * MS)       # an older report arriving late
    assert window.listeners['/recorder'].newest_ns == 50 * MS
    assert window.listeners['/recorder'].reports == 2
    assert window.allows(60 * MS)


def test_a_listener_gone_from_the_graph_no_longer_holds_the_loop():
    window = ProgressWindow(10 * MS)
    window.report('/recorder', 0)
    window.report('/monitor', 100 * MS)
    assert not window.allows(50 * MS)
    assert window.keep_only(['/monitor', '/someone_else']) == ('/recorder',)
    assert window.allows(50 * MS)
    assert list(window.listeners) == ['/monitor']


def test_a_window_of_zero_turns_the_rule_off():
    """Real time: the loop never waits."""
    window = ProgressWindow(0)
    window.report('/recorder', -1)
    assert window.allows(10 ** 12)


def test_a_listener_reports_the_step_it_holds_on_every_topic():
    assert newest_common_ns([7 * MS, 5 * MS, 6 * MS]) == 5 * MS
    assert newest_common_ns([7 * MS, -1]) == -1          # one topic delivered nothing yet
    assert newest_common_ns([]) is None                  # reads none of the loop's topics
