"""``python -m gear_analysis``: the ``gear-analysis`` command."""
import sys

from .cli import main

sys.exit(main())
