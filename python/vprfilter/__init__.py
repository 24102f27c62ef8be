"""vprfilter: visual place recognition with CNN feature-map filtering.

The compiled extension ``vprfilter._vprfilter`` does the work; this package re-exports it.
Every failure the C++ library reports is raised as :class:`vprfilter.Error` (a ``RuntimeError``)
with the library's message, including option values it checks (a negative window, an unknown
key of a sequence dict); an argument of the wrong Python type raises ``TypeError`` and an array
of the wrong dtype or shape ``ValueError``, naming the argument.

``vprfilter.__version_info__`` says which version this is and which OpenMP wait policy the
engine's threads run with (see ``_openmp_wait_policy`` below).
"""

import os as _os
import warnings as _warnings


def _openmp_runtime_loaded():
    """Whether GNU OpenMP (libgomp) is already mapped into this process (e.g. by cv2 or torch)."""
    try:
        with open("/proc/self/maps") as maps:
            return any("libgomp" in line for line in maps)
    except OSError:  # not Linux: nothing to tell
        return False


def _openmp_wait_policy():
    """Runs before the extension loads libgomp, which reads OMP_WAIT_POLICY once, when it loads.

    OpenMP threads that spin while they wait collapse when other processes share the cores (the
    CLI measured 116 frames/s against 3-15 from Python with the default policy; docs/benchmarks.md).
    The CLI runs with PASSIVE unless the user chose a policy; so does this module: it sets the
    variable for the load only and restores the environment afterwards, so child processes see the
    user's environment unchanged. Returns (policy, origin) for __version_info__.
    """
    user = _os.environ.get("OMP_WAIT_POLICY")
    if user is not None:
        return user, "environment"
    if _openmp_runtime_loaded():
        _warnings.warn(
            "vprfilter: the OpenMP runtime (libgomp) was loaded before vprfilter (by cv2, torch, "
            "...), with its default wait policy, which is much slower when other processes share "
            "the cores; import vprfilter first or set OMP_WAIT_POLICY=PASSIVE in the environment",
            RuntimeWarning, stacklevel=3)
        return "default", "OpenMP runtime loaded before vprfilter"
    return "PASSIVE", "set by vprfilter"


_policy, _policy_origin = _openmp_wait_policy()
if _policy_origin == "set by vprfilter":
    _os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        from . import _vprfilter
    finally:
        del _os.environ["OMP_WAIT_POLICY"]
else:
    from . import _vprfilter
from ._vprfilter import *  # noqa: F401,F403,E402

__version__ = _vprfilter.__version__
__version_info__ = {
    "version": __version__,
    # The policy the OpenMP threads run with: PASSIVE, the user's OMP_WAIT_POLICY, or "default"
    # when libgomp was loaded (and read the variable) before vprfilter.
    "omp_wait_policy": _policy,
    # "set by vprfilter" | "environment" | "OpenMP runtime loaded before vprfilter"
    "omp_wait_policy_origin": _policy_origin,
}
__all__ = [name for name in dir(_vprfilter) if not name.startswith("_")]
