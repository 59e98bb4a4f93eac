"""mrjax.planning (work in progress)."""
