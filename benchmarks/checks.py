"""What a run over DDS must equal to count: the offline simulator's summary."""


def summary_problems(summary: dict, offline: dict) -> list:
    """Return the metrics in which a run over DDS differs from the offline simulator."""
    return [f'{key}: {summary[key]!r} over DDS, {offline[key]!r} offline' for key in offline
            if key not in ('wall_time_s', 'realtime') and summary[key] != offline[key]]
