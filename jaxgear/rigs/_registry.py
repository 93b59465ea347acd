"""The rig registry: every built-in rig, its builder, its provenance and its recordings.

One table (`RIGS`) that `rig()`, `jaxgear params` (provenance), the CLI's ``--rig``
choices, the dataset spec and `jaxgear fit` / `jaxgear diagnose` (which rig and
bearing go with a recording format) all read. Adding a rig: a module with its builder
and `PROVENANCE` (as `_cwru.py`), then one `RigEntry` here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from .._errors import ParameterError
from .._model.rig import Rig
from . import _cwru, _mfpt, _unsw

#: The rig everything defaults to: the seed's 34-DOF UNSW gearbox.
DEFAULT_RIG = "unsw"


@dataclasses.dataclass(frozen=True)
class RigEntry:
    """One built-in rig.

    Attributes:
        name: the name ``rig(name)`` takes.
        build: builds the rig from components (no arguments).
        provenance: dotted path -> source tag ([S] stated, [D] derived, [A] assumed);
            paths not listed fall back to the generic tags of `jaxgear.provenance`.
        summary: one line for ``--help`` and the README.
        recording_format: the `Recording.meta["format"]` of this rig's measured records
            (``load_recording``), or None: `jaxgear fit` and `jaxgear diagnose` pick
            this rig and its sensor bearing for such a record.
        fitted: file name in ``jaxgear/data`` of parameters fitted to measured records
            (``rig(name, fitted=True)``), or None.
    """

    name: str
    build: Callable[[], Rig]
    provenance: dict[str, str]
    summary: str
    recording_format: str | None = None
    fitted: str | None = None


RIGS: dict[str, RigEntry] = {
    e.name: e
    for e in (
        RigEntry("unsw", _unsw.unsw_rig, _unsw.PROVENANCE,
                 "the 34-DOF UNSW gearbox of the seed (default)"),
        RigEntry("cwru", _cwru.cwru_rig, _cwru.PROVENANCE,
                 "CWRU motor rig, drive-end SKF 6205 and fan-end SKF 6203",
                 recording_format="cwru", fitted="cwru_fitted.toml"),
        RigEntry("mfpt", _mfpt.mfpt_rig, _mfpt.PROVENANCE,
                 "MFPT rig, NICE test bearing under 100 lbf", recording_format="mfpt"),
    )
}  # fmt: skip


def rig_names(*, fitted: bool = True) -> tuple[str, ...]:
    """Every name `rig` accepts (with the ``NAME-fitted`` forms when ``fitted``)."""
    names = tuple(RIGS)
    if fitted:
        names += tuple(f"{n}-fitted" for n, e in RIGS.items() if e.fitted)
    return names


def rig_for_format(fmt: str | None) -> str:
    """The built-in rig of a recording format (``Recording.meta["format"]``), else the
    default rig."""
    for e in RIGS.values():
        if e.recording_format is not None and e.recording_format == fmt:
            return e.name
    return DEFAULT_RIG


def rig(name: str = DEFAULT_RIG, *, fitted: bool = False) -> Rig:
    """A built-in rig by name (`RIGS`): ``unsw`` (the 34-DOF gearbox, default), ``cwru``
    or ``mfpt``.

    ``fitted=True`` (or the name ``cwru-fitted``): the rig with the parameters fitted
    to measured records, read from the package's ``jaxgear/data/<file>`` by
    `jaxgear.load_config` (which rigs have one: `RigEntry.fitted`).
    """
    if not isinstance(name, str):
        raise ParameterError(f"rig name must be a string, got {type(name).__name__}")
    if name.endswith("-fitted"):
        name, fitted = name[: -len("-fitted")], True
    entry = RIGS.get(name)
    if entry is None:
        raise ParameterError(f"unknown rig {name!r}; known: {', '.join(rig_names())}")
    if not fitted:
        return entry.build()
    if entry.fitted is None:
        have = [n for n, e in RIGS.items() if e.fitted]
        raise ParameterError(f"no fitted parameters for rig {name!r}; fitted: {have}")
    from importlib.resources import files

    from .._params import load_config

    text = files("jaxgear").joinpath("data", entry.fitted).read_text("utf-8")
    return load_config(text, entry.build())
