"""mrjax.sim (work in progress)."""
