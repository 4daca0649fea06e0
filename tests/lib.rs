//! The slower suites of thermoloco live in this package's `[[test]]` targets (`make test-slow`).
