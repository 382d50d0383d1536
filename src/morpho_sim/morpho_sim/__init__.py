"""MorphoCopter dynamics, a PX4 stand-in speaking MAVLink and a motion-capture emulator."""
