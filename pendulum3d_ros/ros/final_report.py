"""
The nodes' final reports as files: what `pendulum3d run` reads once the set has ended.

A node that ends writes its figures (counts, losses, laws, ...) as ``NODE.json`` into the
folder named by the environment variable `REPORTS_ENV`, which the supervisor sets for the
processes it starts; without it nothing is written (a node under ``ros2 launch``). The file
is written next to its final name and renamed over it, so a reader sees the whole report or
none, never a part (a node killed mid-write leaves no report). Nothing here depends on the log
format (``RCUTILS_CONSOLE_OUTPUT_FORMAT``): the log line `final report: {JSON}` is for people.
"""

import json
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Dict, Mapping, Optional

from pendulum3d_ros.core import jsonfile

REPORTS_ENV = 'PENDULUM3D_REPORTS'
SUFFIX = '.json'


def folder(env: Optional[Mapping] = None) -> Optional[Path]:
    """Return the reports folder `env` (default os.environ) names, None if none."""
    value = (os.environ if env is None else env).get(REPORTS_ENV)
    return Path(value) if value else None


def write(node: str, figures: dict, env: Optional[Mapping] = None) -> Optional[Path]:
    """Write `figures` as `node`'s report (atomically); return its path, None without a folder."""
    where = folder(env)
    if where is None:
        return None
    path = where / f'{node}{SUFFIX}'
    handle, temporary = tempfile.mkstemp(prefix=f'.{node}-', suffix='.tmp', dir=where)
    try:
        with os.fdopen(handle, 'w') as out:
            out.write(jsonfile.compact(figures))
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return path


def process_figures() -> dict:
    """Return this process's id and CPU time so far [s] (every thread): what its node cost."""
    return {'pid': os.getpid(), 'cpu_s': time.process_time()}


def read(where: os.PathLike) -> Dict[str, dict]:
    """Return {node: figures} of the reports in folder `where` (none if it does not exist)."""
    found = {}
    for path in sorted(Path(where).glob(f'*{SUFFIX}')):
        found[path.name[:-len(SUFFIX)]] = json.loads(path.read_text(), parse_constant=_strict)
    return found


def clear(where: os.PathLike) -> Path:
    """Make `where` an empty reports folder (a previous run's reports removed); return it."""
    where = Path(where)
    where.mkdir(parents=True, exist_ok=True)
    for path in where.glob(f'*{SUFFIX}'):
        path.unlink()
    return where


def _strict(word: str):
    raise ValueError(f'a final report holds {word}, which is not JSON')


class FinalReportFile:
    """Mixin for a node with `final_report()` and `NODE_NAME`: `close()` writes the file too."""

    def close(self) -> None:
        """Write the final report's file once, then close as the next class does (the log)."""
        if not getattr(self, '_report_written', False):
            self._report_written = True
            try:
                write(self.NODE_NAME, {**self.final_report(), 'process': process_figures()})
            except OSError as error:
                print(f'[{self.NODE_NAME}] error: the final report was not written: {error}',
                      file=sys.stderr)
        super().close()
