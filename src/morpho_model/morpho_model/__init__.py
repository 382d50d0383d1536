"""MorphoCopter(4-2) vehicle model: parameters, alpha geometry, inertia, control effectiveness, width, tilt design, four-bar linkage. Pure numpy."""
