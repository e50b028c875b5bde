//! SE(3) and SO(3) Lie groups (in progress).
