"""
The run summary of ``pendulum3d simulate --json`` (same keys) from a recording alone.

What is read and the fallbacks without custom_data: `pendulum3d_ros.analysis.recording`.
The series stream through the run summary, so memory does not grow with the bag.
"""

from dataclasses import replace

import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.recording import (find_topics, metadata, Recording, schema_text,
                                               stamped_vector, stderr_note)
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.run_report import Description
from pendulum3d_ros.core.summary import RunSummary, StampJoin
from pendulum3d_ros.plumbing.topic_table import topic

#: x1 stamps read for dt when custom_data has none (their median step).
_DT_SAMPLES = 1001
_METRIC_TOPICS = ('x1', 's', 'torque', 'active_controller')
# Read for the number of states the plant published (`unjoined`), by stamp only.
_STATE_TYPE = topic('state').type_name


def _settle_tol(recording: Recording, settle_tol) -> float:
    spec = recording.run.spec
    if settle_tol is not None:      # checked as the run's option is (ParameterError, the bound)
        spec = replace(spec, settle_tol=settle_tol)
    return spec.settle_tol


def _t_c(recording: Recording, note) -> float:
    run = recording.run
    if run.T_c is None:
        note(f'bag {recording.path} has no T_c in custom_data; taking T_c = {run.t_c} s')
    return run.t_c


def bag_metrics(bag_dir, settle_tol=None, note=stderr_note) -> dict:
    """
    Return the keys of ``pendulum3d simulate --json`` computed from a recording alone.

    x1 from /x1, s from /s and u from /torque, joined by header stamp (ns), stream through
    the run summary (`pendulum3d_ros.core.summary`) as they are read, so memory stays flat
    whatever the bag's length; only control steps present in all three count (``steps``);
    ``unjoined`` counts the others by reason, against the states on /state (stamps
    0 ... n - 1; None without it). ``laws``: each name on /active_controller from its log
    time, the recorder's sim clock when it received it (a /clock every `clock_period` = 10
    steps: a few ms before or after the step the law answered first, which the run summary
    gives exactly from the controller; in lockstep at most the plant's `listener_window`
    steps off), the first from 0 s.
    The rest comes from custom_data, with the fallbacks of the module docstring.

    :param settle_tol: |x1| below which the run counts as settled; default custom_data's
        ``settle_tol``, else every run's default (`core.summary.SETTLE_TOL`).
    :param note: called with a sentence for each fallback worth telling (default: stderr).
    :raises BagError: when the bag is missing, damaged, lacks a series, or has no step with
        all three.
    """
    source = bag_dir
    folder = bag.bag_folder(bag.bag_files(source)[0])
    custom, span = metadata(folder, note)
    recording = Recording(folder, custom, span)
    run = RunSummary(_t_c(recording, note), _settle_tol(recording, settle_tol))
    join = StampJoin(run)
    topics = find_topics(source, _METRIC_TOPICS)
    for name in ('x1', 's', 'torque'):
        if name not in topics:
            raise BagError(f'bag {recording.path} has no /{name} messages')
    parts = {topics['x1']: 'x1', topics['s']: 's', topics['torque']: 'u'}
    state = find_topics(source, ('state',)).get('state')
    x1_stamps = []           # the first few, for dt when custom_data has none
    newest_state = -1
    wanted = sorted(set(topics.values()) | ({state} if state else set()))
    for message in bag.read_messages(source, topics=wanted):
        if message.topic == state:
            if message.type_name == _STATE_TYPE:
                newest_state = max(newest_state, bag.leading_stamp_ns(message.data))
            continue
        part = parts.get(message.topic)
        if part is None:
            recording.controllers.append(
                (message.log_time, bag.decode_message(message).data))
            continue
        stamp, values = stamped_vector(message.type_name, message.data, schema_text(message))
        join.add(part, stamp, values)
        if part == 'x1' and len(x1_stamps) < _DT_SAMPLES:
            x1_stamps.append(stamp)
    if not run.steps:
        raise BagError(f'bag {recording.path}: no control step with x1, s and torque all '
                       'present')
    spec = recording.run.spec
    dt = spec.dt
    if dt is None and len(x1_stamps) > 1:
        dt = float(np.median(np.diff(np.array(sorted(x1_stamps), dtype=np.int64)))) * 1e-9
    duration = spec.duration
    if duration is None and dt is not None:
        duration = run.steps * dt
    wall = recording.run.wall_time_s
    if wall is None:
        wall = recording.log_span_ns * 1e-9
    if recording.controller is None:
        note(f'bag {recording.path} names no controller (no custom_data controller, no '
             '/active_controller)')
    plant_states = None
    if newest_state >= 0 and dt:
        plant_states = round(newest_state / (dt * 1e9)) + 1
    described = Description(recording.named_scenario, recording.controller, spec.integrator,
                            dt, duration)
    return run.summary(described, wall, recording.laws(), join.unjoined(plant_states)).json()
