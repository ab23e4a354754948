"""Exception types of the analysis package: bad input is an error that says what is wrong."""
from __future__ import annotations


class AnalysisError(ValueError):
    """Base class of every input error raised by gear_analysis."""


class InsufficientDataError(AnalysisError):
    """The record holds fewer complete revolutions than the analysis window needs.

    Attributes
    ----------
    needed_revolutions : float
        Complete revolutions the window needs [1].
    available_revolutions : float
        Complete revolutions found in the longest usable stretch(es) of the record [1].
    """

    def __init__(self, needed_revolutions: float, available_revolutions: float, detail: str = ''):
        self.needed_revolutions = float(needed_revolutions)
        self.available_revolutions = float(available_revolutions)
        msg = (f'record too short: the window needs {needed_revolutions:g} complete revolutions, '
               f'the record has {available_revolutions:g}')
        super().__init__(msg + (f' ({detail})' if detail else ''))


class NonMonotonicAngleError(AnalysisError):
    """An encoder angle does not move strictly in one direction (it must be unwrapped)."""


class NonFiniteSampleError(AnalysisError):
    """A signal contains NaN or infinite samples."""


class MissingTopicError(AnalysisError):
    """A bag lacks a topic or channel that the analysis needs."""


class NonStationaryError(AnalysisError):
    """The window spans an operating-point change (the mean LTE moves between revolutions)."""


class GapError(AnalysisError):
    """Sample-index bookkeeping is inconsistent (overlapping or out-of-order blocks)."""
