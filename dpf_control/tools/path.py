"""``dpf_path``: publish a path of lines and arcs on ``/path`` (transient-local).

Examples::

    dpf_path "start 0 0 0; line 5; arc 3 90; line 4; arc -2 90"
    dpf_path --file path.yaml --once
    dpf_path --csv poses.csv --dense 0.05

The path comes from a spec (text form, see :mod:`dpf_control.core.paths.pathspec`), ``--file``
(YAML or text form) or ``--csv`` (rows ``x,y,yaw`` in m, m, rad; a header line is skipped; read as
the sparse pose form). It is sent sparse (one pose per segment end, exact) or, with ``--dense
SPACING``, sampled every ``SPACING`` metres: below 0.25 m (the controller reads poses further
apart as the sparse form) and at most :data:`MAX_DENSE_POSES` poses.

Exit codes: 0 sent (with ``--once``: and received); 2 bad arguments or a malformed path (naming
the option); 1 a file that cannot be read, no subscriber within ``--timeout`` with ``--once``,
or a ROS failure (one line, ``--debug`` for the traceback). ``--ros-args ... [--]`` is passed
to the node (e.g. ``-r __ns:=/r1``).
"""

from __future__ import annotations

import argparse
import io
import math
import os
import sys

import numpy as np

from dpf_control.core.errors import PathError
from dpf_control.core.inputs import InputFileError, read_text
from dpf_control.core.paths.path import DENSE_MAX_MEDIAN_SPACING, GeometricPath, from_poses
from dpf_control.core.paths.pathspec import MAX_FILE_BYTES, load_path_file, parse_spec_text
from dpf_control.ros.path_message import to_message
from dpf_control.tools.cli import (
    ToolError,
    add_debug_flag,
    check_ros_args,
    run_tool,
    split_ros_args,
)
from dpf_control.tools.publish import frame_id, timeout_seconds, topic_name

PROG = 'dpf_path'
MAX_DENSE_POSES = 100_000
"""Most poses ``--dense`` sends (a 10 km path every 0.1 m; the message is 6 MB)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dpf_path', description='Publish a path of lines and arcs on /path.',
        epilog='Text form: start X Y HEADING_DEG; line LENGTH; arc RADIUS ANGLE_DEG; '
               'turn ANGLE_DEG (lengths m, angles deg).')
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument('spec', nargs='?', help='path in the text form (quote it)')
    src.add_argument('--file', help='path file: YAML or text form')
    src.add_argument('--csv', help='CSV of poses x,y,yaw (m, m, rad), sparse form')
    parser.add_argument('--dense', type=float, metavar='SPACING',
                        help='send poses every SPACING m instead of one per segment end')
    parser.add_argument('--frame', type=frame_id, default='odom',
                        help='frame_id (default: odom)')
    parser.add_argument('--topic', type=topic_name, default='path',
                        help='topic (default: path, relative: in the namespace of '
                             '--ros-args -r __ns:=/r1)')
    parser.add_argument('--once', action='store_true',
                        help='exit once a subscriber got it (default: stay up, latched)')
    parser.add_argument('--timeout', type=timeout_seconds, default=5.0,
                        help='seconds to wait for a subscriber (default: 5)')
    return add_debug_flag(parser)


def dense_pose_count(path: GeometricPath, spacing: float) -> int:
    """How many poses :func:`~dpf_control.core.paths.path.to_poses` makes at ``spacing`` (at
    most)."""
    return math.floor(path.length / spacing + 1e-9) + 2


def check_dense(path: GeometricPath, spacing: float) -> None:
    """``ValueError`` naming ``--dense`` when ``spacing`` is out of range for ``path``."""
    if not (math.isfinite(spacing) and 0.0 < spacing < DENSE_MAX_MEDIAN_SPACING):
        raise ValueError(f'--dense SPACING must be in (0, {DENSE_MAX_MEDIAN_SPACING:g}) m (the '
                         'controller reads poses further apart as the sparse form), got '
                         f'{spacing:g}')
    count = dense_pose_count(path, spacing)
    if count > MAX_DENSE_POSES:
        raise ValueError(f'--dense {spacing:g} makes {count} poses for {path.length:g} m; at '
                         f'most {MAX_DENSE_POSES} (choose SPACING >= '
                         f'{path.length / (MAX_DENSE_POSES - 2):.3g} m or send it sparse)')


def _readable(name: str) -> None:
    """:class:`ToolError` (exit 1) when the file ``name`` cannot be opened.

    A file larger than :data:`MAX_FILE_BYTES` is a ``PathError`` (a usage error): no path
    within the limits needs that much text.
    """
    try:
        with open(name, 'rb') as f:
            size = os.fstat(f.fileno()).st_size
    except OSError as err:
        raise ToolError(f'cannot read {name}: {err.strerror or err}') from None
    if size > MAX_FILE_BYTES:
        raise PathError(f'{name} is {size / 2**20:.0f} MiB; a path file is at most '
                        f'{MAX_FILE_BYTES >> 20} MiB')


def load(args: argparse.Namespace) -> GeometricPath:
    """The path the arguments name; :class:`PathError` when it is malformed."""
    if args.file:
        _readable(args.file)
        return load_path_file(args.file)
    if args.csv:
        _readable(args.csv)
        try:        # bounded: a device or a pipe has no size to check beforehand
            text = read_text(args.csv, limit=MAX_FILE_BYTES, what='path file')
        except OSError as err:
            raise ToolError(f'cannot read {args.csv}: {err.strerror or err}') from None
        except InputFileError as err:
            raise PathError(str(err)) from err
        try:
            poses = np.loadtxt(io.StringIO(text), delimiter=',', ndmin=2,
                               skiprows=_header_rows(text))
        except ValueError as err:
            raise PathError(f'cannot read {args.csv}: {err}') from err
        if poses.shape[1] != 3:
            raise PathError(f'{args.csv}: expected 3 columns x,y,yaw, got {poses.shape[1]}')
        return from_poses(poses, form='sparse')
    return parse_spec_text(args.spec)


def _header_rows(text: str) -> int:
    first = text.split('\n', 1)[0]
    try:
        [float(v) for v in first.split(',')]
    except ValueError:
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(own)
    check_ros_args(parser, ros_args)
    return run_tool(PROG, lambda: publish(parser, args, ros_args), debug=args.debug)


def publish(parser: argparse.ArgumentParser, args: argparse.Namespace,
            ros_args: list[str]) -> int:
    if args.dense is not None and not args.dense > 0.0:
        parser.error(f'--dense SPACING must be positive, got {args.dense}')
    try:
        path = load(args)
        if args.dense is not None:
            check_dense(path, args.dense)
    except (PathError, ValueError) as err:
        parser.error(str(err))
    from nav_msgs.msg import Path as PathMsg

    from dpf_control.bags.topics import PATH
    from dpf_control.ros.qos import qos_profile
    from dpf_control.tools.publish import publish_once

    msg = to_message(path, args.frame, args.dense)
    form = f'dense, every {args.dense:g} m' if args.dense else 'sparse'
    banner = '\n'.join([f'{args.topic}: {len(path.segments)} segments, {path.length:.3f} m, '
                        f'{len(msg.poses)} poses ({form}), frame {args.frame}',
                        *(f'  {i}: {seg}' for i, seg in enumerate(path.segments))])
    # Ctrl-C and SIGTERM end the spinning between callbacks, then exit 0 (publish_once)
    return publish_once('dpf_path', PathMsg, args.topic, msg, qos_profile(PATH),
                        once=args.once, timeout=args.timeout, args=ros_args, what='the path',
                        banner=banner)


if __name__ == '__main__':
    sys.exit(main())
