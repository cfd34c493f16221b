"""Build the DC motor FMU of ``models/dc_motor`` (or any source FMU) for this platform.

The committed source is an FMI 2.0 *source* FMU: ``modelDescription.xml`` (whose
``<SourceFiles>`` lists the C files, for co-simulation and model exchange) and
``sources/``. :func:`build_fmu` copies it into a temporary folder, compiles it
with the machine's C compiler through fmpy's generic CMake project
(``fmpy/c-code/CMakeLists.txt``, which also supplies the FMI 2.0 and 3.0
headers), installs the shared library into ``binaries/<platform>/`` and zips
the result into a ``.fmu`` that holds both the binary and the sources. An
FMI 3.0 source FMU (its C files listed in ``sources/buildDescription.xml``,
e.g. ``tests/fmus/dc_motor_fmi3``) builds the same way, into
``binaries/<architecture>-<system>/``. Nothing is downloaded; CMake and a C
compiler must be installed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import tempfile
from pathlib import Path

from lqrl._validation import fail
from lqrl.errors import DependencyError
from lqrl.io.atomic import atomic_write

__all__ = ["DEFAULT_FMU_NAME", "build_fmu", "default_source"]

#: File name of the FMU written by ``lqrl fmu build`` without ``--out``.
DEFAULT_FMU_NAME = "dc_motor.fmu"


def default_source() -> Path:
    """The DC motor FMU source folder.

    ``models/dc_motor`` of the lqrl checkout when lqrl runs from one (editable
    install), else the copy a wheel installs under ``<prefix>/share/lqrl/models``.
    """
    checkout = Path(__file__).resolve().parents[2] / "models" / "dc_motor"
    if checkout.is_dir():
        return checkout
    return Path(sysconfig.get_path("data")) / "share" / "lqrl" / "models" / "dc_motor"


def _check_source(source: Path) -> Path:
    if not (source / "modelDescription.xml").is_file() or not (source / "sources").is_dir():
        raise fail("source", "a source FMU folder with modelDescription.xml and sources/ "
                   "(models/dc_motor of the lqrl repository)", str(source))
    return source


def _run(command: list[str], what: str) -> None:
    """Run a build command; a failure raises with the tail of its output."""
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-15:])
        raise DependencyError(
            f"{what} failed (exit status {done.returncode}); a working C compiler and CMake "
            f">= 3.15 are needed (e.g. 'apt-get install build-essential cmake' or "
            f"'pip install cmake'). Output:\n{tail}")


def build_fmu(out: str | os.PathLike[str] = DEFAULT_FMU_NAME,
              source: str | os.PathLike[str] | None = None, *, all_warnings: bool = True) -> Path:
    """Compile a source FMU into a binary FMU for this platform.

    Parameters
    ----------
    out : path-like
        The ``.fmu`` file to write (its folder is created; an existing file is
        replaced only once the build has succeeded).
    source : path-like, optional
        Source FMU folder; default :func:`default_source`.
    all_warnings : bool
        Compile with all warnings enabled (``-Wall -Wextra -Wpedantic``).

    Returns
    -------
    pathlib.Path
        The absolute path of the FMU written.

    Raises
    ------
    InvalidParameterError
        If ``source`` is not a source FMU folder or ``out`` does not end in ``.fmu``.
    DependencyError
        If CMake or the C compiler is missing or the compilation fails.
    """
    import fmpy
    from fmpy.build import create_cmake_settings

    src = _check_source(Path(source) if source is not None else default_source())
    target = Path(out).expanduser().resolve()
    if target.suffix != ".fmu":
        raise fail("out", "a file name ending in .fmu", str(out))
    if target.is_dir():
        raise fail("out", "a file name ending in .fmu, not an existing directory", str(out))
    for folder in (target.parent, *target.parent.parents):   # created if missing
        if folder.exists():
            if not folder.is_dir():
                raise fail("out", f"a path inside a directory ({folder} is a file)", str(out))
            if not os.access(folder, os.W_OK):
                raise fail("out", "a path in a writable directory", str(out))
            break
    cmake = shutil.which("cmake")
    if cmake is None:
        raise DependencyError("building the FMU needs CMake >= 3.15 on the PATH; install it "
                              "with 'apt-get install cmake' or 'pip install cmake'")
    cmake_project = Path(fmpy.__file__).resolve().parent / "c-code"
    with tempfile.TemporaryDirectory(prefix="lqrl-fmu-build-") as tmp:
        unzipped, build_dir = Path(tmp) / "fmu", Path(tmp) / "build"
        shutil.copytree(src, unzipped, ignore=shutil.ignore_patterns("*.fmu", "__pycache__"))
        build_dir.mkdir()
        create_cmake_settings(unzipped, build_dir, all_warnings=all_warnings)
        _run([cmake, "-S", str(cmake_project), "-B", str(build_dir)], "CMake configuration")
        _run([cmake, "--build", str(build_dir), "--target", "install", "--config", "Release"],
             "Compilation of the FMU")
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(target, lambda tmp: fmpy.util.create_zip_archive(tmp, unzipped))
    return target
