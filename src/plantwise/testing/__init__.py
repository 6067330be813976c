"""Tools for testing plantwise: hostile calls of the public API (:mod:`plantwise.testing.fuzz`)."""
