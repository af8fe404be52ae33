"""Build of twin's compiled kernels (the metadata lives in pyproject.toml).

One optional C extension, ``twin.model.kernels._native`` (twin/model/kernels/_native.c):
CPython's limited API (3.11) and the buffer protocol only, so building needs a C compiler and
nothing else (no numpy headers), and one abi3 wheel per platform serves every CPython >= 3.11.
Flags: ``-O3`` and ``-ffp-contract=off`` (no fused multiply-adds: the kernel's results are
bitwise the same on every path, with or without the tangent map, on any number of threads);
nothing machine-specific (an AVX2 variant is compiled alongside and chosen at run time when
the CPU has it; _native.c's header says where).

The extension is optional: where no compiler works (``CC=/bin/false``, none on the PATH) the
build says so in one line and installs twin without it; twin then runs its numpy kernels
(twin/model/kernels, ``TWIN_KERNELS``). ``TWIN_REQUIRE_NATIVE=1`` makes a failed compile an
error instead (the wheel builds: a wheel without its kernels is not shipped).
"""

import os
import sys
import sysconfig

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# -g0: no debug information in the wheel (a third of its size)
UNIX_FLAGS = ["-O3", "-ffp-contract=off", "-fno-math-errno", "-std=c11", "-g0"]
MSVC_FLAGS = ["/O2", "/fp:precise", "/std:c11"]  # C11: _native.c's compound literals
# A free-threaded CPython (3.13t) has no limited API: build a version-specific extension there.
LIMITED = not sysconfig.get_config_var("Py_GIL_DISABLED")
REQUIRED = os.environ.get("TWIN_REQUIRE_NATIVE", "").strip() not in ("", "0")


class BuildExt(build_ext):
    """Compiler-specific flags (MSVC does not take GCC's); a failed compile is reported and
    skipped (the numpy kernels take over) unless ``TWIN_REQUIRE_NATIVE`` is set."""

    def build_extensions(self):
        msvc = self.compiler.compiler_type == "msvc"
        for ext in self.extensions:
            ext.extra_compile_args = (MSVC_FLAGS if msvc else UNIX_FLAGS) + list(
                ext.extra_compile_args or [])
            if not msvc:
                ext.libraries = list(ext.libraries or []) + ["m"]
        super().build_extensions()

    def run(self):
        try:
            super().run()
        except Exception as exc:  # no compiler, a broken one, missing Python headers
            self._skip(exc)

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as exc:
            self._skip(exc)

    @staticmethod
    def _skip(exc: Exception) -> None:
        if REQUIRED:
            raise exc
        print(f"twin: the compiled kernels were not built ({type(exc).__name__}: "
              f"{str(exc).strip().splitlines()[-1] if str(exc).strip() else 'no detail'}); "
              "twin will use its numpy kernels (slower; a C compiler and a reinstall give "
              "the native ones)", file=sys.stderr)


# the wheel's tag: cp311-abi3 (bdist_wheel's option; the extension's name gets .abi3.so)
options = {"bdist_wheel": {"py_limited_api": "cp311"}} if LIMITED else {}

setup(
    ext_modules=[
        Extension(
            "twin.model.kernels._native",
            sources=["twin/model/kernels/_native.c"],
            depends=["twin/model/kernels/_magnus_core.h", "twin/model/kernels/_helix_core.h",
                     "twin/model/kernels/_statics_core.h"],
            py_limited_api=LIMITED,
            define_macros=[("Py_LIMITED_API", "0x030B0000")] if LIMITED else [],
            optional=not REQUIRED,
        )
    ],
    cmdclass={"build_ext": BuildExt},
    options=options,
)
