//! Fixed-size extended Kalman filter (in progress).
