"""Reading TOML configuration with errors that name the file and the key.

Every key of a table must be used, with the right type: an unknown, missing or mistyped
key raises :class:`~prcontact.errors.ConfigError` naming the file and the dotted key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from prcontact.errors import ConfigError
from prcontact.io import read_checked

_TOML_FIX = "give the path of a valid TOML file"


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, with a clear error for a missing, empty, unreadable or invalid file.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    ConfigError
        Naming the file and what is wrong with it.
    """
    return read_checked(
        path, lambda p: tomllib.loads(p.read_bytes().decode()), "TOML", ConfigError, _TOML_FIX
    )


class Table:
    """A TOML table being read: every key must be used, each with the right type.

    Parameters
    ----------
    data : dict
        The table as parsed by tomllib.
    path : str
        Dotted path of the table in the file (for messages), ``""`` at the top level.
    file : str
        The file (for messages).
    """

    def __init__(self, data: dict[str, Any], path: str, file: str) -> None:
        self.data = data
        self.path = path
        self.file = file
        self.used: set[str] = set()

    def error(self, message: str) -> ConfigError:
        """An error about this table, prefixed with the file.

        Parameters
        ----------
        message : str
            What is wrong and how to fix it.

        Returns
        -------
        ConfigError
            To be raised by the caller.
        """
        return ConfigError(f"{self.file}: {message}")

    def where(self, key: str) -> str:
        """Dotted path of a key of this table.

        Parameters
        ----------
        key : str
            The key.

        Returns
        -------
        str
            For example ``model.legs[0].l1``.
        """
        return f"{self.path}.{key}" if self.path else key

    def _get(self, key: str, required: bool) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                typo = difflib.get_close_matches(key, [k for k in self.data if k not in self.used])
                hint = f"; is '{self.where(typo[0])}' a misspelling of it?" if typo else "; add it"
                raise self.error(f"missing key '{self.where(key)}'{hint}")
            return None
        return self.data[key]

    def _type_error(self, key: str, expected: str, value: Any) -> ConfigError:
        return self.error(
            f"'{self.where(key)}' must be {expected}, got {value!r} ({type(value).__name__})"
        )

    def number(self, key: str, default: float | None = None) -> float:
        """A finite number (int or float in the file).

        Parameters
        ----------
        key : str
            The key.
        default : float, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        float
            The value.
        """
        value = self._get(key, default is None)
        if value is None:
            return float(default)  # type: ignore[arg-type]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self._type_error(key, "a number", value)
        if not math.isfinite(value):
            raise self.error(f"'{self.where(key)}' must be finite, got {value!r}")
        return float(value)

    def integer(self, key: str, default: int | None = None) -> int:
        """An integer.

        Parameters
        ----------
        key : str
            The key.
        default : int, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        int
            The value.
        """
        value = self._get(key, default is None)
        if value is None:
            return int(default)  # type: ignore[arg-type]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self._type_error(key, "an integer", value)
        return value

    def boolean(self, key: str, default: bool | None = None) -> bool:
        """A boolean (true / false).

        Parameters
        ----------
        key : str
            The key.
        default : bool, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        bool
            The value.
        """
        value = self._get(key, default is None)
        if value is None:
            return bool(default)
        if not isinstance(value, bool):
            raise self._type_error(key, "true or false", value)
        return value

    def string(self, key: str, default: str | None = None) -> str:
        """A string.

        Parameters
        ----------
        key : str
            The key.
        default : str, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        str
            The value.
        """
        value = self._get(key, default is None)
        if value is None:
            return str(default)
        if not isinstance(value, str):
            raise self._type_error(key, "a string", value)
        return value

    def vector(self, key: str, length: int, default: tuple[float, ...] | None = None) -> tuple:
        """A list of ``length`` finite numbers.

        Parameters
        ----------
        key : str
            The key.
        length : int
            Required number of entries.
        default : tuple of float, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        tuple of float
            The values.
        """
        value = self._get(key, default is None)
        if value is None:
            return tuple(default)  # type: ignore[arg-type]
        ok = isinstance(value, list) and len(value) == length
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok or not all(math.isfinite(v) for v in value):
            raise self.error(
                f"'{self.where(key)}' must be a list of {length} finite numbers, got {value!r}"
            )
        return tuple(float(v) for v in value)

    def strings(self, key: str, default: tuple[str, ...] | None = None) -> tuple[str, ...]:
        """A list of strings.

        Parameters
        ----------
        key : str
            The key.
        default : tuple of str, optional
            Value if the key is absent; without a default the key is required.

        Returns
        -------
        tuple of str
            The values.
        """
        value = self._get(key, default is None)
        if value is None:
            return tuple(default)  # type: ignore[arg-type]
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise self._type_error(key, "a list of strings", value)
        return tuple(value)

    def vector2(self, key: str) -> tuple[float, float]:
        """A required 2-vector ``[x, y]``.

        Parameters
        ----------
        key : str
            The key.

        Returns
        -------
        tuple of float
            The two values.
        """
        return self.vector(key, 2)  # type: ignore[return-value]

    def table(self, key: str, required: bool = True) -> Table | None:
        """A sub-table.

        Parameters
        ----------
        key : str
            The key.
        required : bool
            Whether the table must be present.

        Returns
        -------
        Table or None
            The sub-table, ``None`` if absent and not required.
        """
        value = self._get(key, required)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.error(f"'{self.where(key)}' must be a table, got {value!r}")
        return Table(value, self.where(key), self.file)

    def tables(self, key: str) -> list[Table]:
        """A required array of tables (``[[key]]``).

        Parameters
        ----------
        key : str
            The key.

        Returns
        -------
        list of Table
            The tables, in file order.
        """
        value = self._get(key, True)
        if not (isinstance(value, list) and all(isinstance(v, dict) for v in value)):
            raise self.error(f"'{self.where(key)}' must be an array of tables ([[{key}]])")
        return [Table(v, f"{self.where(key)}[{i}]", self.file) for i, v in enumerate(value)]

    def build(self, factory: type, **kwargs: Any) -> Any:
        """Construct a dataclass, naming this table if its validation rejects a value.

        Parameters
        ----------
        factory : type
            The class.
        **kwargs
            Its arguments.

        Returns
        -------
        object
            The instance.
        """
        try:
            return factory(**kwargs)
        except ConfigError as e:
            raise self.error(f"in [{self.path}]: {e}") from None

    def finish(self) -> None:
        """Raise for any key of the table that was not read (unknown or misspelt).

        Raises
        ------
        ConfigError
            Naming the first unknown key and the keys this table accepts.
        """
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            where = f"in [{self.path}]" if self.path else "at the top level"
            raise self.error(
                f"unknown key '{self.where(unknown[0])}' {where}; expected one of: "
                f"{', '.join(sorted(self.used))}"
            )


def load_dataclass(factory: type, table: Table | None) -> Any:
    """Build a frozen dataclass from a table: each field is a key, defaults make keys optional.

    Supported field types: ``float``, ``int``, ``bool``, ``str``, fixed-length tuples of
    numbers (``tuple[float, float]``), tuples of strings (``tuple[str, ...]``),
    ``X | None`` (absent means the default), and nested dataclasses (sub-tables; absent
    means the default).

    Parameters
    ----------
    factory : type
        A dataclass whose fields all have defaults or are given in the table.
    table : Table or None
        The table; ``None`` gives the defaults.

    Returns
    -------
    object
        The instance.

    Raises
    ------
    ConfigError
        For unknown, missing or mistyped keys, or values the dataclass rejects.
    """
    if table is None:
        return factory()
    hints = typing.get_type_hints(factory)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(factory):
        if not f.init:
            continue
        kind = hints[f.name]
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        has_default = default is not None or f.default is None
        optional = isinstance(kind, types.UnionType) and type(None) in typing.get_args(kind)
        if optional:
            kind = next(a for a in typing.get_args(kind) if a is not type(None))
        if f.name not in table.data and (has_default or optional):
            table.used.add(f.name)
            continue
        if dataclasses.is_dataclass(kind):
            values[f.name] = load_dataclass(kind, table.table(f.name))
        elif kind is float:
            values[f.name] = table.number(f.name)
        elif kind is bool:
            values[f.name] = table.boolean(f.name)
        elif kind is int:
            values[f.name] = table.integer(f.name)
        elif kind is str:
            values[f.name] = table.string(f.name)
        elif typing.get_origin(kind) is tuple:
            args = typing.get_args(kind)
            if args and args[0] is str:
                values[f.name] = table.strings(f.name)
            elif len(args) == 2 and args[1] is Ellipsis:
                raise TypeError(f"load_dataclass: variable-length {kind} of {factory.__name__}")
            else:
                values[f.name] = table.vector(f.name, len(args))
        else:  # pragma: no cover - a programming error, not a user error
            raise TypeError(f"load_dataclass: unsupported field type {kind} of {factory.__name__}")
    table.finish()
    return table.build(factory, **values)


def load_file(factory: type, path: str | Path) -> Any:
    """Build a frozen dataclass from a TOML file (see :func:`load_dataclass`).

    Parameters
    ----------
    factory : type
        The dataclass.
    path : str or Path
        The file.

    Returns
    -------
    object
        The instance.

    Raises
    ------
    ConfigError
        For a missing or unreadable file, or an unknown, missing or mistyped key (naming
        the key and the file).
    """
    path = Path(path)
    return load_dataclass(factory, Table(read_toml(path), "", str(path)))
