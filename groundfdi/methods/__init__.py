"""Reusable estimators and tests (pure numerics, no I/O): the building blocks of the pipelines."""
