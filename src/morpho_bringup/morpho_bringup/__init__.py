"""The `morpho` CLI and the node-graph runner for the MorphoCopter stack."""
