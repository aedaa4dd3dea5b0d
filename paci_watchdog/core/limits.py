"""Bounds shared by the core, the check and the edge: a leaf, so that none of them imports another for a number."""

# m (and m/s): positions, sizes and growth beyond this (100 km) are no robot cell's, and their squares in the
# distance bounds would overflow to inf (then NaN): refused as bad input rather than judged
MAX_LENGTH = 1e5

# m: an obstacle step shorter than this is standing (no direction of motion): the scenario semantics' threshold;
# the compiled frames (check.kernels) and the numpy ones (core.obstacles.segment_frames) both read it here
MOVING_STEP = 1e-9
