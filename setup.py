"""Build of the optional compiled inner loop (``cocarry_env.loop._fast_loop``); metadata is in pyproject.toml.

The extension needs a C++17 compiler and, at build time only, the headers of pybind11,
Eigen and Pinocchio (header-only use: nothing is linked but the C++ runtime), all taken from
PyPI through ``[build-system] requires``. If it cannot be built the package still installs
and the env runs its pure-Python path (``EnvConfig(backend="python")``), which computes the
same numbers more slowly.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pybind11.setup_helpers import Pybind11Extension
from setuptools import setup


def _cmeel_include(subdir: str) -> str:
    """The ``cmeel.prefix/include`` folder that holds ``subdir`` (pip's build env first)."""
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "include"
        if (candidate / subdir).is_dir():
            return str(candidate)
    raise RuntimeError(f"cmeel.prefix/include/{subdir} not found on sys.path (build requirements missing?)")


# The loop's headers (the laws' kernels and the solver beside the controllers, the Book's parts
# beside the loop): a change to one rebuilds the extension.
_HEADERS = [str(p) for folder in ("controllers/wbc", "cocarry_env/loop")
            for p in sorted(Path(folder).glob("*.hpp"))]


def _extensions() -> list[Pybind11Extension]:
    try:
        # The repository root too: the loop includes controllers/wbc/kernels.hpp.
        include = [str(Path(__file__).resolve().parent), _cmeel_include("pinocchio"),
                   _cmeel_include("eigen3") + "/eigen3"]
    except RuntimeError as exc:
        print(f"warning: not building cocarry_env.loop._fast_loop: {exc}", file=sys.stderr)
        return []
    return [
        Pybind11Extension(
            "cocarry_env.loop._fast_loop",
            ["cocarry_env/loop/_fast_loop.cpp"],
            depends=_HEADERS,
            include_dirs=include,
            cxx_std=17,
            # Pinocchio's joint variant needs these Boost.MPL limits (its CMake config sets them).
            define_macros=[
                ("NDEBUG", None),
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
            ],
            # No fused multiply-adds: the compiled path should round like the Python one.
            extra_compile_args=["-O2", "-ffp-contract=off", "-Wno-deprecated-declarations"],
            optional=True,
        )
    ]


setup(ext_modules=_extensions())
