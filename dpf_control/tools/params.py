"""``make params``: write ``config/controller.yaml`` and ``config/sim.yaml`` from the nodes'
parameter tables (``--check``: write nothing, exit 1 naming the files that differ)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpf_control.core.nodes.shipped import shipped_files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m dpf_control.tools.params',
        description='Write config/controller.yaml and config/sim.yaml from the parameter '
                    'tables (the defaults, ranges and descriptions the nodes declare).')
    parser.add_argument('--config-dir', type=Path,
                        default=Path(__file__).resolve().parents[2] / 'config',
                        help='directory of the parameter files (default: the source tree\'s '
                             'config/)')
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 if a file differs from its table')
    args = parser.parse_args(argv)
    stale = []
    for name, text in shipped_files().items():
        path = args.config_dir / name
        if not path.is_file() or path.read_text() != text:
            stale.append(str(path))
            if not args.check:
                path.write_text(text)
    if args.check and stale:
        print(f'{parser.prog}: error: out of date: {", ".join(stale)} '
              '(run: make params)', file=sys.stderr)
        return 1
    for path in stale:
        print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
