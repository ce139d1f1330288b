"""
A recorded run with the viz node: the Foxglove layout against the bag, and `bag animate`.

One short upright run (viz on, recorded) serves the module. The layout's topics and field
paths are resolved against the ros2msg schemas the bag stores, by a parser of this test's own;
the clip's frames are checked for what they must show (the body's colour, moving; the
||x1|| trace growing), against a clip of the same bag rendered from another start.
"""

import json
from pathlib import Path
import re

from helpers.paths import REPO
import imageio_ffmpeg
import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.animate import animate
from pendulum3d_ros.bag.layout import LAYOUT_NAME, layout_text
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.launch import run_closed_loop
from PIL import Image
import pytest

DURATION = 1.5
BODY = (0xf2, 0x8e, 0x2b)        # the centre of mass marker's colour in animate.py
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string'}


@pytest.fixture(scope='module')
def recorded(tmp_path_factory, module_domain_id):
    folder = tmp_path_factory.mktemp('viz') / 'run'
    outcome = run_closed_loop(RunSpec('upright', duration=DURATION, record=str(folder), viz=True,
                                      domain=module_domain_id), progress=False)
    assert not outcome.messages, outcome.messages
    return folder


def _definitions(schema_text: str, root: str) -> dict:
    """Return {pkg/Type: [(field type, field name)]} of a ros2msg schema text."""
    parts = re.split(r'\n=+\nMSG: (\S+)\n', '\n' + schema_text)
    names = [root] + parts[1::2]
    found = {}
    for name, text in zip(names, parts[0::2]):
        package = name.split('/')[0]
        fields = []
        for line in text.splitlines():
            line = line.split('#')[0].strip()
            if not line or '=' in line.split()[-1] or len(line.split()) < 2:
                continue
            kind, field = line.split()[:2]
            base = re.sub(r'\[.*\]$', '', kind)
            if base == 'Header':
                base = 'std_msgs/Header'
            elif base not in PRIMITIVES and '/' not in base:
                base = f'{package}/{base}'
            fields.append((base.replace('/msg/', '/'), field))
        found[name.replace('/msg/', '/')] = fields
    return found


def _resolve(definitions: dict, type_name: str, path: list) -> str:
    """Return the type at the end of the field `path` of `type_name` (AssertionError if none)."""
    current = type_name.replace('/msg/', '/')
    for step in path:
        fields = {name: kind for kind, name in definitions[current]}
        assert step in fields, f'{current} has no field {step!r} (fields: {sorted(fields)})'
        current = fields[step]
    return current


def _layout_references(data: dict) -> dict:
    """Collect the plot paths, 3D topics and frames (followed, fixed, set, grid) of a layout."""
    found = {'paths': [], 'topics': [], 'followed': [], 'frames': set()}
    for panel_id, config in data['configById'].items():
        if panel_id.startswith('Plot!'):
            found['paths'] += [s['value'] for s in config['paths']]
        if panel_id.startswith('3D!'):
            found['topics'] += list(config['topics'])
            found['followed'].append(config['followTf'])
            found['frames'] |= {config['followTf'], config['fixedFrame']}
            found['frames'] |= {key.removeprefix('frame:') for key in config['transforms']}
            found['frames'] |= {layer['frameId'] for layer in config['layers'].values()}
    return found


def test_layout_paths_exist_in_the_recorded_schemas(recorded):
    text = (recorded / LAYOUT_NAME).read_text()
    assert text == (REPO / 'foxglove' / LAYOUT_NAME).read_text() == layout_text()
    refs = _layout_references(json.loads(text))
    assert len(refs['paths']) == 1 + 3 + 3 + 6 and refs['topics'] == ['/viz/markers']
    summary = {t.name: t for t in bag.summarize(recorded).topics}
    schemas = {}
    for message in bag.read_messages(recorded):
        schemas.setdefault(message.topic, message)
    for path in refs['paths']:
        topic, *fields = [part for part in path.split('.') if not part.startswith('@')]
        assert topic in summary and summary[topic].message_count > 0, f'{path}: no {topic}'
        message = schemas[topic]
        definitions = _definitions(message.schema.text, message.type_name)
        assert _resolve(definitions, message.type_name, fields) == 'float64', path
    for topic in refs['topics']:
        assert summary[topic].type_name == 'visualization_msgs/msg/MarkerArray'
    body = bag.decode_message(schemas['/viz/body'])
    # The view follows the world (the transform's parent): up stays up.
    assert refs['followed'] == [body.header.frame_id] == ['world']
    assert refs['frames'] == {body.child_frame_id, body.header.frame_id}
    markers = bag.decode_message(schemas['/viz/markers']).markers
    assert {m.header.frame_id for m in markers} == {'world'}


def _frames(path: Path) -> list:
    image = Image.open(path)
    frames = []
    for i in range(image.n_frames):
        image.seek(i)
        frames.append(np.asarray(image.convert('RGB'), dtype=int))
    return frames


def _body_centre(frame, tolerance=40):
    near = (np.abs(frame.astype(int) - np.array(BODY)).sum(axis=2) < tolerance).nonzero()
    assert near[0].size > 20, 'the body (its orange marker) is not in the frame'
    return np.array([near[0].mean(), near[1].mean()])


def test_animation_frames_show_the_motion(recorded, tmp_path):
    gif = animate([recorded], tmp_path / 'clip.gif', speed=0.5, fps=4)
    frames = _frames(gif)
    assert len(frames) == int(np.floor((DURATION - 0.01) * 4 / 0.5)) + 1
    centres = [_body_centre(f) for f in frames]
    # Upright from hanging: the body rises in the 3D view (image rows grow downwards).
    assert centres[-1][0] < centres[0][0] - 10, centres
    drawn = [int((np.abs(f - 255).sum(axis=2) > 30).sum()) for f in frames]
    assert drawn[-1] > drawn[0], 'the ||x1|| trace does not grow'
    still = animate([recorded], tmp_path / 'end.png', at=(len(frames) - 1) * 0.5 / 4)
    assert np.abs(_body_centre(_frames(still)[0]) - centres[-1]).max() < 3


def test_animation_side_by_side_and_mp4(recorded, tmp_path):
    clip = animate([recorded, recorded], tmp_path / 'race.mp4', speed=1.0, fps=4)
    reader = imageio_ffmpeg.read_frames(str(clip))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(meta['size'][1], meta['size'][0], 3)
              for f in reader]
    assert len(frames) == int(np.floor((DURATION - 0.01) * 4)) + 1
    width = frames[-1].shape[1]
    left, right = frames[-1][:, : width // 2], frames[-1][:, width // 2:]
    # The same bag twice (h264 shifts colours a little: a wider tolerance).
    assert abs(_body_centre(left, 90)[0] - _body_centre(right, 90)[0]) < 3


def test_animate_refuses_an_unknown_format(recorded, tmp_path, capsys):
    assert main(['bag', 'animate', str(recorded), '--out', str(tmp_path / 'x.avi')]) == 2
    error = capsys.readouterr().err
    assert 'x.avi' in error and '.gif, .mp4, .png' in error, error
    assert not (tmp_path / 'x.avi').exists()
