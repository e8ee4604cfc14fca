"""Errors the analysis core raises for recordings it cannot analyse (not for programming errors)."""


class AnalysisError(ValueError):
    """The recording cannot be analysed as asked; the message says why in a coach's words."""
