"""What every ``jaxgear`` subcommand shares: the parser class, the message line and the
rig options (``--rig``, ``--config``, ``--set``, ``--fault``, ``--fault-width-mm``,
``--fault-clock``, ``--bearing``, ``--shaft-hz``) with the one function that turns them into a rig.

Public as `jaxgear.cli.Parser`, `say`, `add_rig_options` and `build_rig`, so that a
subcommand defined elsewhere (``jaxgear fit``, in `identification`) takes the same
options with the same meaning.
"""

from __future__ import annotations

import argparse
import os
import re
import sys

EPILOG = "Units are SI unless an option says otherwise. Exit status 2: bad input."


class Parser(argparse.ArgumentParser):
    """argparse with jaxgear's error format (one line on stderr, status 2) and negative
    numbers in any float syntax taken as values (``--dt -1e-6``), not as options."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
        )

    def error(self, message):
        command = self.prog.partition(" ")[2]  # "jaxgear simulate" -> "simulate"
        where = f"{command}: " if command else ""
        self.exit(2, f"jaxgear: error: {where}{message} (see {self.prog} --help)\n")


def say(msg: str) -> None:
    """One progress or note line on stderr (stdout carries results only)."""
    print(msg, file=sys.stderr, flush=True)


#: an outer-race fault placed where balls carry less than this share of the most loaded
#: ball's static load (`jaxgear.static_load_share`) is warned of: it makes almost no impacts
LOADED_SHARE = 0.1

#: recording formats of unnamed columns (the first is read): nothing for --channel to pick
PLAIN_ARRAYS = (".npy", ".csv", ".wav")


def same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` name one file (links and relative parts resolved;
    hard links too)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)


def check_distinct_outputs(outputs, inputs=()) -> None:
    """Refuse two outputs of one command that name the same file, or an output that is
    one of the ``inputs``: one would silently replace the other. ``outputs``: (option,
    path or None) pairs, in the order the message names them."""
    from .._errors import ParameterError

    seen: list[tuple[str, str]] = []  # (option, path)
    for option, path in outputs:
        if not path:
            continue
        for m in inputs:
            if same_file(path, m):
                raise ParameterError(f"{option} {path} is the input file: it would be overwritten")
        for first, other in seen:
            if same_file(path, other):
                raise ParameterError(f"{first} and {option} name the same file {path}")
        seen.append((option, path))


def add_rig_options(p: argparse.ArgumentParser, *, fault: str, rig_help: str | None = None):
    """Add the rig options to subcommand parser ``p``; ``fault`` is its ``--fault``
    default (``simulate``: ``ball``, the paper's case; ``fit``: ``none``)."""
    from .._physics.faults import KIND_TABLE  # the fault-kind table: every kind it lists
    from ..rigs import DEFAULT_RIG, rig_names

    names = ", ".join(rig_names())
    p.add_argument(
        "--rig",
        default=None,
        help=rig_help or f"built-in rig: {names} (default {DEFAULT_RIG}, or --config's)",
    )
    p.add_argument("--config", help="TOML parameter file (as printed by 'jaxgear params')")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override one parameter, e.g. operating.shaft_hz=12 or (CWRU) "
        "blocks.de.geometry.kb=9e9; the paths: jaxgear params (repeatable)",
    )
    p.add_argument(
        "--fault",
        default=fault,
        choices=list(KIND_TABLE),
        help=f"fault on the sensor's bearing (default: {fault}; extended_*: a rough arc of "
        "1/8 of the race; outer-race faults sit at the centre of the load zone)",
    )
    p.add_argument(
        "--fault-width-mm",
        type=float,
        default=None,
        help="fault slot width 2x [mm] (default by kind: 0.1778 mm = 0.007 in for races, "
        "0.5 mm for a ball)",
    )
    p.add_argument(
        "--fault-clock",
        type=float,
        default=None,
        metavar="HOUR",
        help="outer-race fault position as CWRU gives it, an hour in [0, 12] seen along "
        "the shaft: 6 the bottom, 3 the +x side, 12 the top (jaxgear.clock_angle; a "
        "gravity-loaded bearing's load zone is at 6); default the centre of the load zone",
    )
    p.add_argument(
        "--bearing",
        help="catalogue bearing for the sensor's block (e.g. skf6205; default the rig's)",
    )
    p.add_argument(
        "--shaft-hz",
        type=float,
        default=None,
        help="shaft speed [Hz] (default the rig's: UNSW 10, CWRU 29.95, MFPT 25)",
    )


def build_rig(a: argparse.Namespace):
    """The rig the rig options of ``a`` describe, and its sensor block: ``--config`` (or
    ``--rig``), then ``--bearing``, ``--shaft-hz``, the fault (``--fault``,
    ``--fault-width-mm``, ``--fault-clock``; its roughness seed ``a.seed`` when present;
    in the sensor's bearing, or in ``a.fault_block`` when a caller sets it) and
    ``--set``."""
    import equinox as eqx

    import jaxgear as jg

    from .._model.rig import sensor_block
    from .._params import load_config, parse_assignment, set_path
    from .._physics.faults import KIND_TABLE
    from ..diagnostics._loaders import check_number
    from ..rigs import DEFAULT_RIG

    seed = getattr(a, "seed", 0)
    check_number(a.shaft_hz, "--shaft-hz")
    check_number(a.fault_width_mm, "--fault-width-mm")
    check_number(seed, "--seed", low=0, strict=False, integer=True, high=2**63 - 2)
    if a.fault == "none" and a.fault_width_mm is not None:
        raise jg.ParameterError("--fault-width-mm needs a fault: --fault is none")
    clock = getattr(a, "fault_clock", None)
    if clock is not None:
        if KIND_TABLE[a.fault].race != "outer":
            raise jg.ParameterError(
                f"--fault-clock places an outer-race fault; --fault is {a.fault} "
                "(an inner-race or ball fault turns with its ring or ball)"
            )
        check_number(clock, "--fault-clock (an hour)", low=0, strict=False, high=12)
    if a.config:
        try:
            with open(a.config, encoding="utf-8") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as e:
            why = getattr(e, "strerror", None) or "not UTF-8 text"
            raise jg.ParameterError(f"cannot read --config {a.config}: {why}") from None
        rig = load_config(text, jg.rig(a.rig or DEFAULT_RIG))
        if a.rig and rig.name != a.rig.removesuffix("-fitted"):
            raise jg.ParameterError(
                f"--config {a.config} is for rig {rig.name!r}, but --rig is {a.rig!r}: "
                "drop --rig (the file's rig is used) or use a config of that rig"
            )
    else:
        rig = jg.rig(a.rig or DEFAULT_RIG)
    block = sensor_block(rig)
    if a.bearing:
        rig = eqx.tree_at(lambda r: r.blocks[block].geometry, rig, jg.bearing(a.bearing))
    if a.shaft_hz is not None:
        rig = set_path(rig, "operating.shaft_hz", a.shaft_hz)
    if a.fault != "none":
        at = getattr(a, "fault_block", None)  # the sensor's bearing by default
        at = at if at in rig.blocks else block
        kind = KIND_TABLE[a.fault]
        width = kind.default_width(rig.blocks[at].geometry)
        width = a.fault_width_mm * 1e-3 if a.fault_width_mm is not None else width
        # an outer-race fault sits where --fault-clock puts it, else at the centre of the
        # load zone (as in the CWRU @6 records)
        angle = None
        if kind.race == "outer" and clock is None:
            angle = jg.load_zone_angle(rig, at)
        elif kind.race == "outer":  # placed by hand: warn where no ball is loaded
            angle = jg.clock_angle(clock)
            share = jg.static_load_share(rig, at, angle)
            if share < LOADED_SHARE:
                centre = jg.clock_hour(jg.load_zone_angle(rig, at))
                say(f"jaxgear: warning: an outer-race fault at {clock:g} o'clock meets balls "
                    f"carrying {100 * share:.0f} % of the most loaded ball's static load on "
                    f"this rig (its load zone is centred at {centre:.1f} o'clock): it makes "
                    "almost no impacts")  # fmt: skip
        rig = jg.with_fault(rig, at, jg.fault(a.fault, width, angle=angle, seed=seed))
    for text in a.set:
        rig = set_path(rig, *parse_assignment(text))
    return rig, block
