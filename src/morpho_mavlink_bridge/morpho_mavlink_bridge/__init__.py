"""PX4 offboard bridge over MAVLink (pymavlink) for the MorphoCopter."""
