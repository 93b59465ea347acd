"""``jaxgear dataset``: argument parsing and the summary line (the work is in
`jaxgear._dataset`)."""

from __future__ import annotations

import argparse
import sys

USAGE = (
    "jaxgear dataset SPEC.toml --out STORE.zarr [--resume] [--workers N | --scheduler ADDRESS] "
    "[--chunk N] [--no-progress]\n       jaxgear dataset --out STORE.zarr --resume    "
    "(the store's own spec)\n       jaxgear dataset --verify STORE.zarr\n"
    "       jaxgear dataset --example [cwru-sim2real]"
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
        help="complete an existing store: re-verify its done chunks (checksums), compute "
        "the rest and any that fail; without SPEC, the store's own spec is used",
    )
    p.add_argument(
        "--verify",
        metavar="STORE",
        help="check every done chunk of a store against its checksum, and report",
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
    p.add_argument(
        "--example",
        nargs="?",
        const="",
        metavar="NAME",
        help="print a documented example spec (NAME: cwru-sim2real, the sim-to-real "
        "training set; default the general example)",
    )
    p.set_defaults(handler=_run)


def _run(a) -> None:
    from .._errors import JaxgearError, ParameterError
    from ..dataset import build_dataset, example_spec, load_spec, parse_spec
    from ..dataset._store import _store_attrs

    if a.example is not None:
        print(example_spec(a.example or None), end="")
        return
    if a.verify:
        _verify(a.verify)
        return
    if not a.spec and not (a.resume and a.out):
        raise ParameterError(
            "give a spec: jaxgear dataset SPEC.toml --out STORE.zarr (or --example)"
        )
    if not a.out:
        raise ParameterError("--out STORE.zarr is required")
    if a.chunk is not None and a.chunk < 1:
        raise ParameterError(f"--chunk must be an integer >= 1, got {a.chunk}")
    if a.spec:
        spec = load_spec(a.spec)  # every sample's parameters are checked before any work
    else:  # --resume of a store: its own spec
        spec = parse_spec(_store_attrs(a.out)["spec"])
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
    repaired = f"; {r.repaired} done chunk(s) failed verification, recomputed" * bool(r.repaired)
    print(
        f"jaxgear: wrote {r.path}: {r.n_samples} samples in {r.n_chunks} chunks of {r.chunk} "
        f"({r.computed} computed, {r.skipped} already done{repaired}) in {r.seconds:.1f} s",
        file=sys.stderr,
    )


def _verify(store: str) -> None:
    """``--verify``: one line on stderr; a corrupt or incomplete store is an error."""
    from .._errors import JaxgearError
    from ..dataset import verify_dataset

    r = verify_dataset(store)
    fix = f"recompute with: jaxgear dataset --out {store} --resume"
    if r.corrupt:
        listed = ", ".join(map(str, r.corrupt[:10])) + (", ..." if len(r.corrupt) > 10 else "")
        raise JaxgearError(
            f"{store}: {len(r.corrupt)} of {r.done} done chunk(s) fail verification "
            f"(chunks {listed}); {fix}"
        )
    if r.done < r.n_chunks:
        raise JaxgearError(
            f"{store}: incomplete, {r.done} of {r.n_chunks} chunks done (those verified); {fix}"
        )
    how = "checksums match" if r.checksums else "readable (a store without checksums)"
    print(f"jaxgear: {store}: {r.n_chunks} chunks verified, {how}", file=sys.stderr)
