"""The one topic table against what the nodes really create and what the README shows."""


from helpers.paths import REPO
from pendulum3d_ros.plumbing.topic_table import markdown_table, published_by, TOPICS
from pendulum3d_ros.ros import qos, topics

README = REPO / 'README.md'


def test_readme_shows_the_table():
    assert markdown_table() in README.read_text(), \
        'README topic table differs from plumbing.topic_table'


def test_every_topic_has_an_installed_type_and_a_qos_profile():
    for entry in TOPICS:
        assert topics.message_type(entry.name).__name__ == entry.type_name.rsplit('/', 1)[-1]
        assert entry.qos in qos.PROFILES, entry


def test_each_node_publishes_its_share():
    names = {node: {t.name for t in published_by(node)}
             for node in ('plant', 'reference', 'controller', 'viz')}
    assert names['plant'] == {'/clock', 'state', 'attitude_mrp', 'disturbance', 'applied_torque'}
    assert names['reference'] == {'command', 'command_mrp'}
    assert 'torque' in names['controller'] and 'active_controller' in names['controller']
    assert names['viz'] == {'viz/markers', 'viz/body'}
    # /diagnostics: every node's loop health (ros/diagnostics.py), the one shared topic.
    shared = [t for t in TOPICS if t.publisher == 'plant, controller, recorder, viz']
    assert [t.name for t in shared] == ['/diagnostics']
    assert sum(len(v) for v in names.values()) + len(shared) == len(TOPICS)
