"""The ``jaxgear`` command line: simulate, params, dofs, diagnose, fit, dataset.

User errors exit with status 2 and one line on stderr, never a traceback. All work
runs inside ``jax.enable_x64(True)`` (float64 is the default precision) without
changing JAX's global configuration. Each subcommand lives in its own module with an
``add_parser`` that sets its ``handler``; ``fit`` is `identification`'s, registered as an
entry point and loaded when the parser is built (never at import).
"""

from __future__ import annotations

import argparse
import sys

from ._options import EPILOG, Parser


def _parser() -> argparse.ArgumentParser:
    from . import _dataset, _diagnose, _inspect, _simulate

    p = Parser(prog="jaxgear", description=__doc__.splitlines()[0], epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True)
    _simulate.add_parser(sub)
    _inspect.add_parsers(sub)
    _diagnose.add_parser(sub)
    for entry in _plugin_commands():
        entry.load()(sub)
    _dataset.add_parser(sub)
    return p


def _plugin_commands():
    """Subcommands that other packages register in the entry-point group
    ``jaxgear.commands`` (``fit``: `identification`'s, see pyproject.toml), each a
    function ``add_parser(subparsers)``; loaded only when the parser is built."""
    from importlib.metadata import entry_points

    return sorted(entry_points(group="jaxgear.commands"), key=lambda e: e.name)


def main(argv=None) -> int:
    """Run one command (``argv`` as on the command line) in this process; returns the
    exit status. It leaves JAX's global configuration as it is: the persistent
    compilation cache is the ``jaxgear`` console script's (``jaxgear_command``)."""
    args = _parser().parse_args(argv)
    from .._xla import use_recommended_xla_flags

    use_recommended_xla_flags()  # before JAX's first computation
    import jax

    from .._errors import JaxgearError

    try:
        with jax.enable_x64(True):
            args.handler(args)
    except JaxgearError as e:
        print(f"jaxgear: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
