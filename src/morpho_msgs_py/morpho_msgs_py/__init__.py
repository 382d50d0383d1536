"""Topic names, QoS profiles, frame ids, message converters and ENU/NED, FLU/FRD conversions for the MorphoCopter stack."""
