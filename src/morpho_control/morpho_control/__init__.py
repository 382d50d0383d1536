"""State estimator, position controller and alpha-aware attitude controller for the MorphoCopter."""
