"""``python -m gear_analysis``: the ``gear-analysis`` command."""
import sys

from gear_analysis.cli import main

sys.exit(main())
