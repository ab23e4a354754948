"""Write ``requirements/constraints.txt`` from the distributions installed in a working venv.

Run with that venv's interpreter after a deliberate upgrade::

    .venv/bin/python scripts/freeze_constraints.py > requirements/constraints.txt

Pinned: every ``.dist-info`` distribution, i.e. everything pip installed, setuptools and wheel
included. Left out: the project's own packages (``gear-*``), pip itself, and the ``.egg-info``
records that ``ros-*`` wheels carry inside them (``rclpy-7.1.5-py3.11.egg-info`` and the like): pip
cannot install those names, they come with their wheel.
"""
from __future__ import annotations

import importlib.metadata
import re
import sys

EXCLUDED = re.compile(r'^(gear[-_].*|pip)$', re.IGNORECASE)


def pinned_lines() -> list[str]:
    """``name==version`` for each pip-installed distribution, sorted case-insensitively."""
    pins = {}
    for dist in importlib.metadata.distributions():
        path = getattr(dist, '_path', None)
        if path is None or not str(path).endswith('.dist-info'):
            continue
        name = dist.metadata['Name']
        if name is None or EXCLUDED.match(name):
            continue
        pins[name.lower()] = f'{name}=={dist.version}'
    return [pins[key] for key in sorted(pins)]


def main() -> int:
    """Print the constraints file."""
    print('# Exact versions of the workspace venv, from scripts/freeze_constraints.py')
    print(f'# (Python {sys.version_info.major}.{sys.version_info.minor}, cp311 manylinux '
          'wheels). Used as `pip install -c`: a pin applies only to what is installed.')
    for line in pinned_lines():
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
