"""deltactl's version: one place, read by the package, its results folders and the build."""

__version__ = "0.1.0"
