"""vprfilter: visual place recognition with CNN feature-map filtering.

The compiled extension ``vprfilter._vprfilter`` does the work; this package re-exports it.
Every failure the C++ library reports is raised as :class:`vprfilter.Error` (a ``RuntimeError``)
with the library's message; wrong argument types or array layouts raise ``TypeError`` or
``ValueError`` naming the argument.
"""

from . import _vprfilter
from ._vprfilter import *  # noqa: F401,F403

__version__ = _vprfilter.__version__
__all__ = [name for name in dir(_vprfilter) if not name.startswith("_")]
