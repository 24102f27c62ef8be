"""Builds the `vprfilter` Python package with CMake (the "CMake extension" pattern).

Runs under the interpreter pip runs it with (a venv made from Debian's /usr/bin/python3, see
README.md). The build step configures and builds the CMake target `_vprfilter` of this repository,
then `cmake --install --component python` stages the extension (rpath $ORIGIN) and libvprfilter.so
into the package folder.

VPRFILTER_BUILD_DIR=DIR reuses an existing CMake build folder (configured or not), so nothing is
compiled twice; without it the build goes to build/python-wheel. VPRFILTER_JOBS sets the parallel
jobs (default 2); CMAKE_ARGS (space-separated) adds options to a fresh configure, e.g.
CMAKE_ARGS=-DCMAKE_CXX_COMPILER_LAUNCHER=ccache.
"""

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent
# setuptools' own scratch space (not the CMake build folder's top level).
SETUPTOOLS_BUILD = ROOT / "build" / "setuptools"


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


def run(command):
    print("setup.py: " + " ".join(str(c) for c in command), flush=True)
    subprocess.run([str(c) for c in command], check=True)


def cmake_cache_value(build_dir, key):
    cache = build_dir / "CMakeCache.txt"
    for line in cache.read_text().splitlines():
        if line.startswith(key + ":"):
            return line.split("=", 1)[1]
    return None


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        given = os.environ.get("VPRFILTER_BUILD_DIR")
        build_dir = Path(given).resolve() if given else ROOT / "build" / "python-wheel"
        # The interpreter the extension is compiled for: this one, through any venv symlink.
        python = os.path.realpath(sys.executable)
        if not (build_dir / "CMakeCache.txt").exists():
            run(["cmake", "-S", ROOT, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
                 "-DVPRFILTER_BUILD_PYTHON=ON", "-DVPRFILTER_BUILD_TESTS=OFF",
                 "-DVPRFILTER_BUILD_BENCH=OFF", "-DPython_EXECUTABLE=" + python]
                + shlex.split(os.environ.get("CMAKE_ARGS", "")))
        elif cmake_cache_value(build_dir, "VPRFILTER_BUILD_PYTHON") != "ON":
            run(["cmake", "-B", build_dir, "-DVPRFILTER_BUILD_PYTHON=ON"])
        jobs = os.environ.get("VPRFILTER_JOBS", "2")
        run(["cmake", "--build", build_dir, "--target", "_vprfilter", "-j", jobs])

        stage = Path(self.build_temp).resolve() / "cmake-stage"
        shutil.rmtree(stage, ignore_errors=True)
        run(["cmake", "--install", build_dir, "--component", "python", "--prefix", stage])
        staged = stage / "vprfilter"

        target = Path(self.get_ext_fullpath(ext.name))
        built = staged / target.name
        if not built.exists():
            found = sorted(p.name for p in staged.glob("_vprfilter*"))
            sys.exit("setup.py: {} was not built by {} (found {}): the CMake build folder was "
                     "configured for another Python; reconfigure it with "
                     "-DPython_EXECUTABLE={}".format(target.name, build_dir, found or "nothing",
                                                      python))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(built, target)
        # libvprfilter.so.X.Y (the SONAME the extension needs) as one regular file.
        for library in staged.glob("libvprfilter.so*"):
            if library.is_symlink():
                shutil.copyfile(library.resolve(), target.parent / library.name)


SETUPTOOLS_BUILD.mkdir(parents=True, exist_ok=True)
setup(
    packages=["vprfilter"],
    package_dir={"": "python"},
    ext_modules=[CMakeExtension("vprfilter._vprfilter")],
    cmdclass={"build_ext": CMakeBuild},
    options={
        "build": {"build_base": str(SETUPTOOLS_BUILD)},
        "egg_info": {"egg_base": str(SETUPTOOLS_BUILD)},
    },
    zip_safe=False,
)
