"""mrjax.control (work in progress)."""
