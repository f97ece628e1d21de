"""Package namespaces whose public names are imported on first use.

Each package's ``__init__.py`` maps its public names to the modules that define them
(``_PUBLIC``) and takes its module ``__getattr__`` and ``__dir__`` from
:func:`lazy_namespace`: ``import prcontact.control`` then imports none of its modules, and
``prcontact.control.RobotStack`` only those that class needs. So a robot PC that imports
the robot side never loads the offline stack through a package's namespace.

A public name is never the name of one of the package's own modules: importing that
module binds its name in the package, which would then mean the module or the function
depending on what was imported before (``prcontact.pipeline.compare`` stays the module;
the job is ``prcontact.compare``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from importlib import import_module


def lazy_namespace(
    package: str, public: Mapping[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose public names load on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    public : mapping of str to str
        Each public name and the module that defines it.

    Returns
    -------
    getattr : callable
        ``getattr(name)`` imports the module of a public name and keeps the name in the
        package (later lookups do not come back here); any other name raises
        ``AttributeError``.
    dir : callable
        ``dir()``: the package's names, the public ones not yet imported included.
    """
    namespace = sys.modules[package].__dict__

    def module_getattr(name: str) -> object:
        if name not in public:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(public[name]), name)
        namespace[name] = value
        return value

    def module_dir() -> list[str]:
        return sorted(set(namespace) | set(public))

    return module_getattr, module_dir
