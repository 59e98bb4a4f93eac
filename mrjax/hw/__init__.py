"""mrjax.hw (work in progress)."""
