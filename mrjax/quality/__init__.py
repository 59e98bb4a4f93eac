"""Grasp quality (dissertation Ch. 3): contact models, wrench spaces, metrics."""

from mrjax.quality._containers import ContactSet, WrenchSet

__all__ = ["ContactSet", "WrenchSet"]
