"""Named views of one flat float64 buffer.

The 1 kHz tick runs as one compiled call; every argument costs about 50 ns to pass, so
each object hands its state over as one buffer, and Python reads it through named views
(as MuJoCo's ``mjData`` does). A field is ``(name, shape)``; the views are attributes of
the owner.
"""

from __future__ import annotations

import copy
import math

import numpy as np

Fields = tuple[tuple[str, tuple[int, ...]], ...]


def offsets(fields: Fields) -> list[int]:
    """Where each field starts in its buffer.

    Parameters
    ----------
    fields : tuple of (str, tuple of int)
        Name and shape of each field, in buffer order.

    Returns
    -------
    list of int
        The start of each field, then the buffer's size.
    """
    starts = [0]
    for _, shape in fields:
        starts.append(starts[-1] + math.prod(shape))
    return starts


def bind(owner: object, buffer: np.ndarray, fields: Fields) -> None:
    """Set ``owner.<name>`` to the view of ``buffer`` of each field.

    Parameters
    ----------
    owner : object
        Gets one attribute per field.
    buffer : numpy.ndarray
        Flat float64 buffer of :func:`offsets`'s size.
    fields : tuple of (str, tuple of int)
        Name and shape of each field.
    """
    for (name, shape), start in zip(fields, offsets(fields), strict=False):
        setattr(owner, name, buffer[start : start + math.prod(shape)].reshape(shape))


def copy_with_views(obj: object, memo: dict, layouts: dict[str, Fields]) -> object:
    """A deep copy of ``obj`` whose views are views of its own copy of each buffer.

    Use it as ``__deepcopy__``. ``layouts`` maps the attribute holding a buffer to its
    fields. Objects copied later in the same deep copy (a stack's output, which refers to
    the model's pose) get the new views too, as the memo maps every old view to its new
    one.

    Parameters
    ----------
    obj : object
        The owner of the buffers.
    memo : dict
        The memo of :func:`copy.deepcopy`.
    layouts : dict
        Buffer attribute name -> its fields.

    Returns
    -------
    object
        The copy.
    """
    new = obj.__class__.__new__(obj.__class__)
    memo[id(obj)] = new
    for attribute, fields in layouts.items():
        buffer = getattr(obj, attribute)
        copied = buffer.copy()
        memo[id(buffer)] = copied
        setattr(new, attribute, copied)
        bind(new, copied, fields)
        for name, _ in fields:
            memo[id(getattr(obj, name))] = getattr(new, name)
    for key, value in obj.__dict__.items():
        if key not in new.__dict__:
            new.__dict__[key] = copy.deepcopy(value, memo)
    return new


def as_vector(value: object, name: str, size: int = 3) -> np.ndarray:
    """``value`` as a float64 array of ``size`` values, without a copy where it is one.

    The compiled kernels read their inputs without any check (the ahead-of-time build
    reads a wrong dtype as raw bytes), so every input passes here first.

    Parameters
    ----------
    value : array_like
        The input.
    name : str
        Its name, for the error.
    size : int
        How many values it must have.

    Returns
    -------
    numpy.ndarray
        ``value`` as float64, (size,).

    Raises
    ------
    ValueError
        If ``value`` is not ``size`` numbers.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be {size} numbers: {e}") from None
    if array.shape != (size,):
        raise ValueError(f"{name} must be {size} numbers, got shape {array.shape}")
    return array


def check_output(out: object, name: str, shape: tuple[int, ...] = (3,)) -> None:
    """Raise unless ``out`` is a writable float64 array of ``shape`` (a kernel's output).

    Parameters
    ----------
    out : object
        The output buffer.
    name : str
        Its name, for the error.
    shape : tuple of int
        Its required shape.

    Raises
    ------
    TypeError
        With what ``out`` is instead.
    """
    if not (
        isinstance(out, np.ndarray)
        and out.dtype == np.float64
        and out.shape == shape
        and out.flags.writeable
    ):
        described = (
            f"a {out.dtype} array of shape {out.shape}"
            if isinstance(out, np.ndarray)
            else type(out).__name__
        )
        raise TypeError(
            f"{name} must be a writable float64 array of shape {shape}, not {described}"
        )
