"""mrjax.coordination (work in progress)."""
