"""Build of twin's compiled kernels (the metadata lives in pyproject.toml).

One C extension, ``twin.model._kernels`` (twin/model/_kernels.c): CPython C API and buffer
protocol only, so building needs a C compiler and nothing else (no numpy headers). Flags:
``-O3`` and ``-ffp-contract=off`` (no fused multiply-adds: the kernel's results are bitwise
the same on every path, with or without the tangent map, on any number of threads); nothing
machine-specific (an AVX2 variant is compiled alongside and chosen at run time when the CPU
has it).
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

UNIX_FLAGS = ["-O3", "-ffp-contract=off", "-fno-math-errno", "-std=c11"]
MSVC_FLAGS = ["/O2", "/fp:precise"]


class BuildExt(build_ext):
    """Compiler-specific flags (MSVC does not take GCC's)."""

    def build_extensions(self):
        msvc = self.compiler.compiler_type == "msvc"
        for ext in self.extensions:
            ext.extra_compile_args = (MSVC_FLAGS if msvc else UNIX_FLAGS) + list(
                ext.extra_compile_args or [])
            if not msvc:
                ext.libraries = list(ext.libraries or []) + ["m"]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "twin.model._kernels",
            sources=["twin/model/_kernels.c"],
            depends=["twin/model/_kernels_core.h", "twin/model/_statics_core.h"],
        )
    ],
    cmdclass={"build_ext": BuildExt},
)
