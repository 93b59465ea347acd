"""The ``jaxgear`` command line: simulate, params, dofs, diagnose, fit, dataset.

User errors exit with status 2 and one line on stderr, never a traceback. All work
runs inside ``jax.enable_x64(True)`` (float64 is the default precision) without
changing JAX's global configuration. Each subcommand lives in its own module with an
``add_parser`` that sets its ``handler``; ``fit`` is `identification`'s, registered as an
entry point and loaded when the parser is built (never at import).
"""

from __future__ import annotations

import argparse
import os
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


def _enable_compilation_cache(jax) -> str | None:
    """JAX's persistent compilation cache for the CLI: a second run of the same shape
    loads its program instead of compiling it. Directory: ``JAXGEAR_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/jaxgear/xla`` (``~/.cache/jaxgear/xla``); ``JAXGEAR_CACHE=0``
    turns it off. Returns the directory in use, or None."""
    if os.environ.get("JAXGEAR_CACHE", "1") == "0":
        return None
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.environ.get("JAXGEAR_CACHE_DIR") or os.path.join(root, "jaxgear", "xla")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # an unwritable cache is no reason to fail: compile every time
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def main(argv=None) -> int:
    """Run one command (``argv`` as on the command line) in this process; returns the
    exit status. Called from Python it leaves JAX's global configuration as it is: the
    persistent compilation cache is the ``jaxgear`` command's (`console_main`)."""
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


def console_main() -> int:
    """The ``jaxgear`` command (and ``python -m jaxgear.cli``): a process of its own, so
    it sets JAX's persistent compilation cache (`_enable_compilation_cache`), then runs
    `main`."""
    import jax

    _enable_compilation_cache(jax)
    return main()


if __name__ == "__main__":
    sys.exit(console_main())
