"""``jaxgear dataset``: argument parsing and the summary line (the work is in
`jaxgear._dataset`)."""

from __future__ import annotations

import argparse
import sys

USAGE = (
    "jaxgear dataset SPEC.toml --out STORE.zarr [--resume] [--workers N | --scheduler ADDRESS] "
    "[--chunk N] [--no-progress]\n       jaxgear dataset --example"
)


def add_parser(sub) -> None:
    """Register the ``dataset`` subcommand on the ``jaxgear`` parser's subparsers."""
    p = sub.add_parser(
        "dataset",
        help="build a Monte-Carlo dataset of simulated signals (Zarr)",
        description="Simulate every sample of a dataset spec into a chunked Zarr store. "
        "A killed run is completed with --resume; the result is the same bits.",
        usage=USAGE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", nargs="?", help="dataset spec (TOML; see --example)")
    p.add_argument("--out", help="output Zarr store (a directory), e.g. faults.zarr")
    p.add_argument(
        "--resume",
        action="store_true",
        help="complete an existing store: keep its done chunks, compute the rest",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, metavar="N", help="run chunks on a local Dask cluster of N processes"
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="run chunks on an existing Dask cluster"
    )
    p.add_argument("--chunk", type=int, metavar="N", help="samples per chunk (spec's, default 16)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--example", action="store_true", help="print a documented example spec")
    p.set_defaults(handler=_run)


def _run(a) -> None:
    from ._dataset import build_dataset, example_spec, load_spec
    from ._errors import JaxgearError, ParameterError

    if a.example:
        print(example_spec(), end="")
        return
    if not a.spec:
        raise ParameterError(
            "give a spec: jaxgear dataset SPEC.toml --out STORE.zarr (or --example)"
        )
    if not a.out:
        raise ParameterError("--out STORE.zarr is required")
    spec = load_spec(a.spec)  # every sample's parameters are checked before any work
    try:
        r = build_dataset(
            spec,
            a.out,
            resume=a.resume,
            chunk=a.chunk,
            workers=a.workers,
            scheduler=a.scheduler,
            progress=not a.no_progress,
        )
    except KeyboardInterrupt:
        raise JaxgearError(
            f"interrupted; finished chunks are kept: run again with --resume to complete {a.out}"
        ) from None
    print(
        f"jaxgear: wrote {r.path}: {r.n_samples} samples in {r.n_chunks} chunks of {r.chunk} "
        f"({r.computed} computed, {r.skipped} already done) in {r.seconds:.1f} s",
        file=sys.stderr,
    )
