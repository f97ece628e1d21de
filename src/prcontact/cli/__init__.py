"""The ``prcontact`` command line.

Every subcommand has ``--help``. A bad argument or a bad input file ends with a one-line
``prcontact: error: ...`` on stderr and exit code 2, never a traceback.

The commands are defined by group in this package's modules; :func:`main` runs them.
"""

from __future__ import annotations

import sys

import typer

# each command module registers its commands on base's groups when imported
from prcontact.cli import bench, learning, monitor, reproduce, robot  # noqa: F401
from prcontact.cli.base import EXTRAS, app, bench_app, dataset_app, monitor_app, robot_app
from prcontact.errors import PrcontactError

__all__ = ["EXTRAS", "app", "bench_app", "dataset_app", "main", "monitor_app", "robot_app"]


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit code (2 for bad arguments or bad input files).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code.
    """
    command = typer.main.get_command(app)
    try:
        result = command.main(args=argv, prog_name="prcontact", standalone_mode=False)
    except typer.TyperException as e:  # bad usage: unknown option, bad value, missing arg
        message = e.format_message() if hasattr(e, "format_message") else str(e)
        ctx = getattr(e, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        print(f"prcontact: error: {' '.join(message.split())}{hint}", file=sys.stderr)
        return int(getattr(e, "exit_code", 2) or 2)
    except PrcontactError as e:  # bad input: config file, unreachable pose, ...
        print(f"prcontact: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:  # an optional package this command needs
        package = (e.name or "").partition(".")[0]
        extra = EXTRAS.get(package)
        if extra is None:
            raise
        print(
            f"prcontact: error: this command needs {package}, which is not installed; "
            f"pip install 'prcontact[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print("prcontact: interrupted", file=sys.stderr)
        return 130
    return result if isinstance(result, int) else 0
