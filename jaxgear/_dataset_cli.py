"""``jaxgear dataset``: argument parsing (the work is in `jaxgear._dataset`)."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("dataset", help="build a Monte-Carlo dataset of simulated signals")
    p.set_defaults(handler=_run)


def _run(a) -> None:
    from ._errors import JaxgearError

    raise JaxgearError("jaxgear dataset is being written (issue 6)")
