"""The one exception hierarchy of mrjax (STYLE 15)."""

from __future__ import annotations


class MrjaxError(Exception):
    """Base class of every error mrjax raises on purpose."""


class InputError(MrjaxError, ValueError):
    """Bad input at a public boundary: names the argument and what was expected."""


class FormatError(MrjaxError):
    """A file on disk is corrupt, truncated or of an incompatible version."""


class NotCertifiedError(MrjaxError, RuntimeError):
    """A kernel could not certify an exact result within its buffers."""


def warn_user(message: str, category: type[Warning] = RuntimeWarning) -> None:
    """``warnings.warn`` attributed to the first caller outside the mrjax package (whatever the call depth
    inside it), so that the warning points at the user's line."""
    import os
    import sys
    import warnings

    pkg = os.path.dirname(os.path.abspath(__file__)) + os.sep
    frame, level = sys._getframe(1), 2  # stacklevel 2: the caller of warn_user
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(pkg):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)
