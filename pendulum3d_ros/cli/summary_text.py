"""A run's summary as the command line prints it: one run as a block, several as a table."""

TABLE_COLUMNS = (('scenario', 'scenario', '{}'), ('controller', 'controller', '{}'),
                 ('settling_time_s', 'settle [s]', '{:.3f}'),
                 ('attitude_error_at_tc', '|x1|(T_c)', '{:.2e}'),
                 ('final_attitude_error', '|x1| end', '{:.2e}'),
                 ('max_sliding_norm', 'max |s|', '{:.2e}'),
                 ('peak_torque_norm', 'peak |u| [N m]', '{:.1f}'),
                 ('overshoot_pct', 'overshoot [%]', '{:.3f}'),
                 ('torque_tv_after_settle', 'TV(u) settled', '{:.3g} N m/s'))


def format_summary(summary: dict) -> str:
    """Return a readable block of one run's summary."""
    from pendulum3d_ros.core.summary import explain_unjoined, format_laws
    laws = summary.get('laws') or []
    # One law: its name; after a switch, each law and when it took over.
    named = format_laws(laws) if len(laws) > 1 else summary['controller']
    lines = [f'{summary["scenario"]} / {named} ({summary["integrator"]}, '
             f'dt = {summary["dt"]:g} s, {summary["steps"]} steps, '
             f'{summary["wall_time_s"]:.2f} s wall)']
    for key, label, fmt in TABLE_COLUMNS[2:]:
        value = summary[key]
        lines.append(f'  {label:<16} {"never" if value is None else fmt.format(value)}')
    for i, line in enumerate(explain_unjoined(summary.get('unjoined') or {}, summary['steps'])):
        lines.append(f'  {"unjoined" if i == 0 else "":<16} {line}')
    paced = summary.get('paced')
    if paced:
        lines.append(f'  paced            at most {paced["rate"]:g} x wall time; fell behind '
                     f'{paced["fell_behind"]} times, {paced["lost_s"]:.2f} s (the loop or a '
                     'listener was slower than the rate)')
    realtime = summary.get('realtime')
    if realtime:
        steps = max(realtime['steps'], 1)
        lines.append(f'  real time        {realtime["steps_per_s_wall"]:.0f} steps/s wall; on '
                     f'time {realtime["on_time"] / steps:.2%}, late {realtime["late"]}, missing '
                     f'{realtime["missing"]}; latency p50 {_ms(realtime["latency_p50_ms"])}, '
                     f'p99 {_ms(realtime["latency_p99_ms"])}; {realtime["scheduling"]}')
    return '\n'.join(lines)


def _ms(value) -> str:
    # None: past the histogram's last bin (the report's JSON holds no infinity).
    return 'beyond the histogram' if value is None else f'{value:.3f} ms'


def format_table(summaries) -> str:
    """Return a Markdown table, one row per run."""
    header = '| ' + ' | '.join(label for _, label, _ in TABLE_COLUMNS) + ' |'
    rule = '|' + '|'.join('---' for _ in TABLE_COLUMNS) + '|'
    rows = []
    for summary in summaries:
        cells = []
        for key, _, fmt in TABLE_COLUMNS:
            value = summary[key]
            cells.append('never' if value is None else fmt.format(value))
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join([header, rule] + rows)
