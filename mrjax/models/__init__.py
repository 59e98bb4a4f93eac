"""mrjax.models (work in progress)."""
