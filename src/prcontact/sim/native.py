"""The MuJoCo library that the ``mujoco`` package ships and its bindings load, for the
plant's kernels (:mod:`prcontact.sim.kernels`), which call its C functions by address."""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco

_PATTERNS = ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll")


def _library() -> ctypes.CDLL:
    package = Path(mujoco.__file__).parent
    for pattern in _PATTERNS:
        for path in sorted(package.glob(pattern)):
            library = ctypes.CDLL(str(path))
            library.mj_versionString.restype = ctypes.c_char_p
            if library.mj_versionString().decode() == mujoco.mj_versionString():
                return library
    raise ImportError(
        f"prcontact needs the MuJoCo library of the mujoco package (one of {_PATTERNS} in "
        f"{package}, of version {mujoco.mj_versionString()}) and found none: reinstall it "
        "with pip install --force-reinstall mujoco"
    )


LIBRARY = _library()


def address(name: str) -> int:
    """The address of MuJoCo's C function ``name``.

    Parameters
    ----------
    name : str
        For example ``"mj_step1"``.

    Returns
    -------
    int
        The function's address.
    """
    return ctypes.cast(getattr(LIBRARY, name), ctypes.c_void_p).value


MJ_STEP1 = address("mj_step1")
MJ_STEP2 = address("mj_step2")
