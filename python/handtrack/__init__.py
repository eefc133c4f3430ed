"""handtrack: articulated hand motion capture from monocular video.

A Monte Carlo Nelder-Mead simplex tracker (Lin, Wu & Huang) with a C++ core.
"""

from . import _core

__version__ = "0.1.0"

__all__ = ["_core", "__version__"]
