"""hydromanip: power of fluid-driven robot arms along a task path, with MVE, MFE and MPE."""

__version__ = "0.1.0"
