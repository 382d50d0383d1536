"""Minimum-snap/jerk trajectories with a fold schedule, mission files and a narrow-gap planner for the MorphoCopter."""
