"""Tests of `hil.native`: which form of a kernel runs, the stale-build guard, both forms' tests."""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.machinery
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from hil import native

ROOT = Path(__file__).resolve().parents[2]
EXT = importlib.machinery.EXTENSION_SUFFIXES[0]
_DIGEST = hashlib.sha256(b"X = 1\n").hexdigest()
#: The tests that pin the kernels' results (bit for bit against the array forms, and the
#: committed reference log replayed with 0 tolerance): run again with the other form.
KERNEL_TESTS = (
    "tests/controller/test_law_kernel.py",
    "tests/controller/test_law.py",
    "tests/controller/test_law_coefficients.py",
    "tests/controller/test_redundancy.py",
    "tests/plant_emulator/test_rk4_kernel.py",
    "tests/plant_emulator/test_rk4_kernel_coupled.py",
    "tests/plant_emulator/test_integrator.py",
    "tests/plant_emulator/test_platform.py",
    "tests/hil/can/test_codec_kernel.py",
    "tests/hil/can/test_packer.py",
    "tests/hil/can/test_parser.py",
    "tests/hil/logs/test_process_replay.py",
)


def _setup_sources() -> tuple[str, ...]:
    """``NATIVE_SOURCES`` of setup.py, read without running setup()."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "NATIVE_SOURCES" for t in node.targets
        ):
            return tuple(ast.literal_eval(node.value))
    raise AssertionError("setup.py has no NATIVE_SOURCES")


def test_setup_compiles_the_listed_modules() -> None:
    assert tuple(s[:-3].replace("/", ".") for s in _setup_sources()) == native.NATIVE_MODULES


def _kernel(tmp: Path, digest: str | None, source: str = "X = 1\n") -> Path:
    (tmp / "mod.py").write_text(source)
    so = tmp / f"mod{EXT}"
    so.write_bytes(b"not an extension")  # never loaded by choose / the guard's fallback
    if digest is not None:
        (tmp / f"mod{native.DIGEST_SUFFIX}").write_text(digest + "\n")
    return so


def test_choose_the_source_alone_is_pure(tmp_path: Path) -> None:
    (tmp_path / "mod.py").write_text("X = 1\n")
    st = native.choose(tmp_path / "mod.py", pure_requested=False)
    assert not st.compiled and "not compiled" in st.reason


def test_choose_a_current_build_runs(tmp_path: Path) -> None:
    so = _kernel(tmp_path, _DIGEST)
    assert native.choose(so, pure_requested=False).compiled
    assert not native.choose(so, pure_requested=True).compiled


@pytest.mark.parametrize("digest", [None, "0" * 64])
def test_choose_a_stale_or_unrecorded_build_does_not_run(
    tmp_path: Path, digest: str | None
) -> None:
    so = _kernel(tmp_path, digest)
    st = native.choose(so, pure_requested=False)
    assert not st.compiled
    assert ("changed since" in st.reason) if digest else ("no mod.native-sha256" in st.reason)


def _package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, digest: str | None) -> str:
    name = f"hilnat_{tmp_path.name.replace('-', '_')}"
    pkg = tmp_path / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    _kernel(pkg, digest)
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    importlib.import_module(name)
    return name


def test_use_checked_loads_the_source_of_a_stale_build(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    pkg = _package(tmp_path, monkeypatch, "0" * 64)
    try:
        with pytest.warns(RuntimeWarning, match="changed since it was compiled"):
            st = native.use_checked(pkg, "mod")
        assert not st.compiled
        module = importlib.import_module(f"{pkg}.mod")  # the .py, not the garbage extension
        assert module.X == 1 and str(module.__file__).endswith("mod.py")
    finally:
        for k in [k for k in sys.modules if k.startswith(pkg)]:
            del sys.modules[k]


def test_use_checked_pure_requested_is_silent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, recwarn: pytest.WarningsRecorder
) -> None:
    monkeypatch.setenv(native.PURE_ENV, "1")
    pkg = _package(tmp_path, monkeypatch, _DIGEST)
    try:
        st = native.use_checked(pkg, "mod")
        assert not st.compiled and native.PURE_ENV in st.reason
        assert importlib.import_module(f"{pkg}.mod").X == 1
        assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    finally:
        for k in [k for k in sys.modules if k.startswith(pkg)]:
            del sys.modules[k]


def test_use_checked_falls_back_to_the_source_when_the_build_does_not_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    pkg = _package(tmp_path, monkeypatch, _DIGEST)  # current digest, garbage extension
    try:
        with pytest.warns(RuntimeWarning, match="does not load"):
            st = native.use_checked(pkg, "mod")
        assert not st.compiled
        module = importlib.import_module(f"{pkg}.mod")
        assert module.X == 1 and str(module.__file__).endswith("mod.py")
    finally:
        for k in [k for k in sys.modules if k.startswith(pkg)]:
            del sys.modules[k]


def test_use_checked_binds_the_current_build_of_this_install() -> None:
    for name in native.NATIVE_MODULES:
        package, _, leaf = name.rpartition(".")
        importlib.import_module(package)  # its __init__ binds the kernel
        st = native.use_checked(package, leaf)  # again: reports what runs
        module = sys.modules[name]
        assert st.compiled == (not str(module.__file__).endswith(".py"))


def _compiler() -> str | None:
    cc = sysconfig.get_config_var("CC") or "cc"
    return shutil.which(shlex.split(cc)[0])


def test_the_install_compiled_the_kernels_where_it_can() -> None:
    """`make` builds the kernels wherever a C compiler is: CI runs them compiled."""
    statuses = native.status()
    if os.environ.get(native.PURE_ENV, "") == "1" or _compiler() is None:
        assert not any(s.compiled for s in statuses)
        return
    stale = [f"{s.module}: {s.reason}" for s in statuses if not s.compiled]
    assert not stale, f"not compiled ({'; '.join(stale)}): run `make` or `pip install -e .`"


def test_the_kernels_tests_pass_with_the_other_form() -> None:
    """The kernels' exactness tests, again with the pure modules (this process: compiled),
    or, where nothing is compiled, with the same form (the guard then must change nothing)."""
    env = dict(os.environ, **{native.PURE_ENV: "1"})
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *KERNEL_TESTS],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    probe = subprocess.run(
        [sys.executable, "-c", "from hil.native import describe; print(describe())"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert " compiled" not in probe.stdout, probe.stdout


@pytest.mark.parametrize(
    ("value", "pure"), [("1", True), ("true", True), ("Yes", True), ("0", False), ("", False)]
)
def test_pure_python_switch_takes_the_usual_spellings(
    monkeypatch: pytest.MonkeyPatch, value: str, pure: bool
) -> None:
    from hil.native import PURE_ENV, pure_requested

    monkeypatch.setenv(PURE_ENV, value)
    assert pure_requested() is pure
