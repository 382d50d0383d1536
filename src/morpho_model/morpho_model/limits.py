"""Physical bounds shared by every layer (files, controllers, the bridge). Pure constants.

One definition each: the mission and world loaders, the controllers' plausibility checks
(morpho_control.plausibility) and the bridge (which may not import the controllers) read
them from here; docs/bad-input.md lists where each is applied.
"""

#: The mocap / world volume: a coordinate beyond 1 km (per axis) is a typo in a file or no
#: position of a body in the lab's tracked volume on a topic.
WORLD_COORD_MAX_M = 1000.0
