"""Link an ament_python package's ``data_files`` into the venv prefix, for an editable install.

An editable (PEP 660) install does not install ``data_files``, yet ament_index_python needs the
marker ``share/ament_index/resource_index/packages/<pkg>`` and nodes may read files from
``share/<pkg>/``. This reads ``data_files`` from the package's ``setup.py`` (by running it with
``setuptools.setup`` captured, in the package folder, as setuptools would) and links every file
into the prefix, so edits to those files show at once, as for the code. Existing links are
replaced; a regular file in the way is replaced by the link.

Usage: ``.venv/bin/python scripts/link_data_files.py src/gear_sim [src/gear_analysis ...]``
"""
from __future__ import annotations

import os
import runpy
import sys


def data_files_of(package_dir: str) -> list[tuple[str, list[str]]]:
    """The ``data_files`` argument that ``package_dir/setup.py`` passes to ``setup()``."""
    import setuptools

    captured: dict = {}
    real_setup = setuptools.setup
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    cwd = os.getcwd()
    argv = sys.argv
    try:
        os.chdir(package_dir)
        sys.argv = ['setup.py']
        runpy.run_path('setup.py', run_name='__main__')
    finally:
        os.chdir(cwd)
        sys.argv = argv
        setuptools.setup = real_setup
    return list(captured.get('data_files', []))


def link_package(package_dir: str, prefix: str) -> int:
    """Link each data file of the package into ``prefix``; return how many."""
    package_dir = os.path.abspath(package_dir)
    count = 0
    for destination, sources in data_files_of(package_dir):
        folder = os.path.join(prefix, destination)
        os.makedirs(folder, exist_ok=True)
        for source in sources:
            target = os.path.join(package_dir, source)
            if not os.path.isfile(target):
                raise SystemExit(f'link_data_files: {target} (data_files of {package_dir}) '
                                 'does not exist')
            link = os.path.join(folder, os.path.basename(source))
            tmp = link + '.tmp-link'
            if os.path.lexists(tmp):
                os.remove(tmp)
            os.symlink(target, tmp)
            os.replace(tmp, link)  # atomic: readers see the old entry or the new link
            count += 1
    return count


def main() -> int:
    """Link the data files of every package folder given."""
    if sys.prefix == sys.base_prefix:
        raise SystemExit("link_data_files: run this with the virtual environment's python")
    for package_dir in sys.argv[1:]:
        count = link_package(package_dir, sys.prefix)
        print(f'link_data_files: {count} files of {package_dir} linked into {sys.prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
