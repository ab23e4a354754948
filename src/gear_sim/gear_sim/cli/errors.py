"""Exceptions of the ``gear-sim`` commands, with their exit statuses (:mod:`gear_sim.cli.main`).

In a module of their own so that ``python -m gear_sim.cli.main`` (where ``main`` runs as
``__main__``) and the subcommand modules raise and catch the same classes.
"""
from __future__ import annotations

EXIT_OK, EXIT_OUTPUT, EXIT_INPUT, EXIT_MODEL, EXIT_INTERNAL = 0, 1, 2, 3, 4


class ModelError(RuntimeError):
    """The model cannot solve this rig; the message says what to change (exit 3)."""


class Terminated(BaseException):
    """SIGTERM arrived (raised from the signal handler, so ``finally`` blocks run)."""
