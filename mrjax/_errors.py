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
