//! Integration tests of ipercept live in `tests/`; this library is empty on purpose.
