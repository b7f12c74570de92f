"""Build hook: the numeric kernels of `hil.native.NATIVE_MODULES`, compiled with mypyc.

Everything else is in pyproject.toml. The kernels are plain Python that mypyc turns into C
extensions with the same arithmetic (docs/performance.md, "Compiled kernels"). The extensions
are optional: without a C compiler the build skips them and the ``.py`` files run.
``HIL_PURE_PYTHON=1`` at build time builds none (and at run time ignores built ones).

Next to each extension the build writes ``<module>.native-sha256``, the sha256 of the source
it compiled, which `hil.native.use_checked` compares with the ``.py`` before it lets the
extension run, so an edited ``.py`` is never shadowed by a stale build.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
# the same list as hil.native.NATIVE_MODULES (tests/hil/test_native.py checks they agree)
NATIVE_SOURCES = (
    "controller/law_kernel.py",
    "plant_emulator/rk4_kernel.py",
    "hil/can/codec_kernel.py",
)
DIGEST_SUFFIX = ".native-sha256"


class BuildWithDigests(build_ext):
    """`build_ext` that records, beside each kernel's extension, the digest of its source."""

    def run(self) -> None:
        super().run()
        for rel in NATIVE_SOURCES:
            module = rel[: -len(".py")].replace("/", ".")
            if module not in {e.name for e in self.extensions}:
                continue
            built = Path(self.get_ext_fullpath(module))
            if not built.is_file():  # optional extension that did not compile
                continue
            digest = hashlib.sha256((HERE / rel).read_bytes()).hexdigest()
            stem = module.rsplit(".", 1)[-1]
            built.with_name(stem + DIGEST_SUFFIX).write_text(digest + "\n")


def native_extensions() -> list[Extension]:
    """mypyc's extensions for the kernels, or none (pure build requested, mypyc absent)."""
    if os.environ.get("HIL_PURE_PYTHON", "") == "1":
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        print("setup.py: mypyc not available, the kernels stay pure Python")
        return []
    exts = mypycify(list(NATIVE_SOURCES), opt_level="3", debug_level="0", separate=True)
    for ext in exts:
        # optional: no C compiler, no extension (the .py runs). No fused multiply-add
        # contraction (gcc contracts by default where the target has FMA): the same
        # rounding as CPython's float arithmetic.
        ext.optional = True
        ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
    return exts


setup(ext_modules=native_extensions(), cmdclass={"build_ext": BuildWithDigests})
