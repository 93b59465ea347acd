"""The ``jaxgear`` console script: the application around the library.

It keeps JAX's persistent compilation cache for its own process, so that a second
run of the same shape loads its program instead of compiling it. It does so through
JAX's own environment variables, set before JAX is first imported; the library
(`jaxgear.cli.main` included) never changes JAX's configuration. Directory:
``JAXGEAR_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxgear/xla`` (``~/.cache/jaxgear/xla``);
``JAXGEAR_CACHE=0`` turns it off. ``python -m jaxgear.cli`` runs the same commands
without it (JAX is imported with the package, before any of this could run).
"""

from __future__ import annotations

import os
import sys


def cache_environment(env=os.environ) -> str | None:
    """Set JAX's persistent-cache variables in ``env`` for this command; returns the
    directory in use, or None (turned off, or not writable: compile every time)."""
    if env.get("JAXGEAR_CACHE", "1") == "0":
        return None
    root = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = env.get("JAXGEAR_CACHE_DIR") or os.path.join(root, "jaxgear", "xla")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # an unwritable cache is no reason to fail
    env["JAX_COMPILATION_CACHE_DIR"] = path
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    return path


def main() -> int:
    """The ``jaxgear`` command: the cache's variables, then `jaxgear.cli.main`."""
    if "jax" not in sys.modules:  # JAX reads them when it is imported
        cache_environment()
    from jaxgear.cli import main as run

    return run()


if __name__ == "__main__":
    sys.exit(main())
