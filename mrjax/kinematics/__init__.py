"""mrjax.kinematics (work in progress)."""
