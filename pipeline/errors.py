"""Exceptions raised by the library; ``cli.py`` turns them into one-line messages."""


class PipelineError(Exception):
    """Base class: an input or a result the pipeline cannot work with."""


class SpecError(PipelineError, ValueError):
    """A robot spec file or mapping is invalid."""


class VideoError(PipelineError):
    """A video cannot be opened, decoded or is inconsistent."""


class TrackingError(PipelineError):
    """Markers cannot be found or followed."""


class CalibrationError(PipelineError):
    """A camera calibration cannot be computed, read or applied."""


class MeasurementError(PipelineError):
    """Kinematics or events cannot be measured from the tracks (e.g. no take-off)."""


class FitError(PipelineError):
    """The model cannot be fitted to the measured motion."""


class PipelineWarning(UserWarning):
    """Something the user should know about an input that can still be analysed."""
