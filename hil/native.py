"""The numeric kernels compiled with mypyc, and the pure-Python fallback.

``pip install -e .`` (``make test``/``make demo``) compiles `NATIVE_MODULES` with mypyc
(`setup.py`): the same source, C doubles in the same operation order, so the results are the
same bit for bit (tests/hil/test_native.py runs the kernels' tests both ways). Next to each
compiled module the build writes the sha256 of the source it compiled (`DIGEST_SUFFIX`).

A compiled module in the source tree (an editable install) shadows its ``.py``: an edit of the
``.py`` would go unseen until the next build. So each package imports its kernel through
`use_checked`, which loads the ``.py`` instead when the compiled module is stale (its
recorded digest is not the ``.py``'s) or when ``HIL_PURE_PYTHON=1``; `status` says which one
runs (``hil doctor`` and the benchmarks print it). Without a C compiler the build skips the
extension and the ``.py`` runs as before.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Final

NATIVE_MODULES: Final = (
    "controller.law_kernel",
    "plant_emulator.rk4_kernel",
    "hil.can.codec_kernel",
)
"""The modules `setup.py` compiles (stdlib imports only: mypyc type-checks what they import)."""
PURE_ENV: Final = "HIL_PURE_PYTHON"


def pure_requested() -> bool:
    """``HIL_PURE_PYTHON`` set to 1, true, yes or on (any case): run the kernels' ``.py``."""
    return os.environ.get(PURE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


"""``HIL_PURE_PYTHON=1`` runs the ``.py`` of every kernel even where a compiled one exists."""
DIGEST_SUFFIX: Final = ".native-sha256"
"""``<module>.native-sha256`` next to the compiled module: sha256 of the ``.py`` it came from."""


@dataclass(frozen=True)
class KernelStatus:
    """Which form of a kernel module runs: ``compiled`` or not, and why, in one line."""

    module: str
    compiled: bool
    reason: str


def source_digest(path: Path) -> str:
    """sha256 (hex) of a source file, as the build records it."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def choose(origin: Path, pure_requested: bool) -> KernelStatus:
    """Whether the module found at ``origin`` (what the import system would load) should run.

    ``origin`` a ``.py``: not built. A compiled module: it runs unless ``pure_requested`` or
    its recorded digest (``<stem>.native-sha256`` beside it) is missing or differs from the
    ``.py`` beside it. Reads files only; imports nothing.
    """
    name = origin.name.split(".", 1)[0]
    if not any(origin.name.endswith(s) for s in importlib.machinery.EXTENSION_SUFFIXES):
        return KernelStatus(name, False, "not compiled (pure Python)")
    if pure_requested:
        return KernelStatus(name, False, f"pure Python ({PURE_ENV}=1)")
    source = origin.with_name(name + ".py")
    digest = origin.with_name(name + DIGEST_SUFFIX)
    if not source.is_file():
        return KernelStatus(name, True, "compiled (mypyc)")
    try:
        recorded = digest.read_text().strip()
    except OSError:
        return KernelStatus(name, False, f"compiled module has no {digest.name}: pure Python")
    if recorded != source_digest(source):
        return KernelStatus(
            name, False, f"{source.name} changed since it was compiled: pure Python"
        )
    return KernelStatus(name, True, "compiled (mypyc)")


def _found(name: str) -> Path:
    """The file the import system would load for ``name`` (not what `sys.modules` holds)."""
    package, _, _leaf = name.rpartition(".")
    path = getattr(sys.modules[package], "__path__", None)
    spec = importlib.machinery.PathFinder.find_spec(name, path)
    if spec is None or spec.origin is None:
        raise ImportError(f"no module {name}")
    return Path(spec.origin)


def use_checked(package: str, leaf: str) -> KernelStatus:
    """Bind ``package.leaf`` to its compiled module if that is current, else to its ``.py``.

    Called from the package's ``__init__`` before anything imports the kernel. A stale build,
    or one that does not load (another Python, a damaged file), warns once (`RuntimeWarning`)
    and the ``.py`` runs; ``HIL_PURE_PYTHON=1`` is silent.
    """
    name = f"{package}.{leaf}"
    if name in sys.modules:
        return next(s for s in status() if s.module == name)
    origin = _found(name)
    st = choose(origin, pure_requested())
    st = KernelStatus(name, st.compiled, st.reason)
    if origin.suffix == ".py":
        return st
    if st.compiled:
        try:
            importlib.import_module(name)
            return st
        except ImportError as err:
            sys.modules.pop(name, None)
            st = KernelStatus(name, False, f"compiled module does not load ({err}): pure Python")
    if PURE_ENV not in st.reason:
        warnings.warn(f"{name}: {st.reason} (reinstall to rebuild)", RuntimeWarning, stacklevel=2)
    _load_source(name, origin.with_name(leaf + ".py"))
    return st


def _load_source(name: str, source: Path) -> None:
    """Import ``name`` from the ``.py`` file ``source`` (into `sys.modules`)."""
    pure = importlib.util.spec_from_file_location(name, source)
    assert pure is not None and pure.loader is not None
    module = importlib.util.module_from_spec(pure)
    sys.modules[name] = module
    try:
        pure.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


def status() -> list[KernelStatus]:
    """Which form of each of `NATIVE_MODULES` runs in this process (importing them)."""
    out = []
    pure = pure_requested()
    for name in NATIVE_MODULES:
        module = importlib.import_module(name)
        origin = Path(getattr(module, "__file__", "") or "")
        compiled = origin.suffix != ".py"
        reason = "compiled (mypyc)" if compiled else choose(_found(name), pure).reason
        out.append(KernelStatus(name, compiled, reason))
    return out


def is_compiled(module: ModuleType) -> bool:
    """True when ``module`` (an imported kernel) is the compiled extension, not its ``.py``."""
    origin = str(getattr(module, "__file__", "") or "")
    return any(origin.endswith(s) for s in importlib.machinery.EXTENSION_SUFFIXES)


def describe() -> str:
    """One line for reports: ``kernels: controller.law_kernel compiled, ...``."""
    return "kernels: " + ", ".join(
        f"{s.module} {'compiled' if s.compiled else 'pure Python'}" for s in status()
    )
