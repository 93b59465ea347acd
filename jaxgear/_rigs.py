"""Built-in rigs, assembled from the same components (``_components.py``).

Every number not published for a rig is labelled [A] (assumed) in `PROVENANCE`, and
`jaxgear params` prints that label next to the value. Tags follow MODEL.md: [S] stated
in a source, [D] derived from [S], [A] assumed by us (to be identified from data).
"""

from __future__ import annotations

from ._components import Spring, pedestal_block
from ._errors import ParameterError
from ._faults import KIND_TABLE
from ._geometry import bearing
from ._rig import Operating, Rig

LBF = 4.4482216152605  # N per pound-force


def _shaft_links(a: str, b: str, k: float, c: float) -> dict[str, Spring]:
    """Bending of the shaft between two bearing blocks, as x and y springs."""
    return {f"shaft_{ax}": Spring(f"{a}.shaft_{ax}", f"{b}.shaft_{ax}", k, c) for ax in ("x", "y")}


def _block_provenance(name: str, source: str) -> dict[str, str]:
    p = {
        "shaft_mass": "[A] rotor mass shared between the two bearings",
        "ped_mass": "[A] housing / end-shield mass",
        "ped_kx": "[A] housing-to-ground stiffness",
        "ped_ky": "[A] housing-to-ground stiffness",
        "ped_cx": "[D] from [A] 5 % damping ratio of the housing",
        "ped_cy": "[D] from [A] 5 % damping ratio of the housing",
        "res_mass": "[A] sprung mass of the bearing resonance (MODEL.md s1)",
        "res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r",
        "res_c": "[D] from [A] 5 % damping ratio (MODEL.md s1)",
        "bear_c": "[A] lubricant-film damping between shaft and housing",
        "slip_fraction": "[A] 1-2 % of ball spacing (MODEL.md s2)",
        "sharpness": "[A] numerical: contact switch width ~ 1/sharpness",
        "load_x": "[S] none",
        "load_y": source,
        "speed_ratio": "[S] bearing on the reference shaft",
    }
    return {f"blocks.{name}.{k}": v for k, v in p.items()}


def cwru_rig() -> Rig:
    """CWRU motor rig: drive-end SKF 6205 (test, sensor) and fan-end SKF 6203 at 1797 rpm.

    0 hp load: the bearings carry the rotor weight only. Accelerometer on the
    drive-end housing at 12 o'clock: the drive-end sprung mass, y.
    """
    common = dict(ped_mass=5.0, ped_k=2e8, ped_zeta=0.05, res_zeta=0.05, bear_c=500.0)
    blocks = {
        "de": pedestal_block(
            bearing("skf6205"), shaft_mass=3.0, res_mass=0.5, res_hz=5000.0, **common
        ),
        "fe": pedestal_block(
            bearing("skf6203"), shaft_mass=3.0, res_mass=0.5, res_hz=6000.0, **common
        ),
    }
    return Rig(
        name="cwru",
        blocks=blocks,
        masses={},
        links=_shaft_links("de", "fe", 5e7, 50.0),
        operating=Operating(shaft_hz=1797.0 / 60.0),
        sensor="de.res_y",
    )


def mfpt_rig() -> Rig:
    """MFPT rig: NICE test bearing (sensor) under a radial load, on a shaft at 25 Hz.

    The support bearing is assumed to be the same type [A]. Radial load 100 lbf, the
    load of the ``*_vload_3`` records in ../shared/data [S].
    """
    common = dict(ped_mass=5.0, ped_k=2e8, ped_zeta=0.05, res_zeta=0.05, bear_c=500.0)
    blocks = {
        "test": pedestal_block(
            bearing("mfpt"),
            shaft_mass=2.0,
            res_mass=0.5,
            res_hz=4000.0,
            load_y=-100.0 * LBF,
            **common,
        ),
        "support": pedestal_block(
            bearing("mfpt"), shaft_mass=2.0, res_mass=0.5, res_hz=6000.0, **common
        ),
    }
    return Rig(
        name="mfpt",
        blocks=blocks,
        masses={},
        links=_shaft_links("test", "support", 5e7, 50.0),
        operating=Operating(shaft_hz=25.0),
        sensor="test.res_y",
    )


_OPERATING = {
    "operating.gravity": "[S] standard gravity",
    "operating.cage_angle0": "[A] cage angle at t = 0",
    "operating.force_psd": "[A] broadband bearing excitation, off by default",
    "operating.force_band": "[A] its bandwidth; 0 = off (default)",
}
_LINKS = {
    "links.shaft_x.k": "[A] shaft bending stiffness between the bearings",
    "links.shaft_y.k": "[A] shaft bending stiffness between the bearings",
    "links.shaft_x.c": "[A]",
    "links.shaft_y.c": "[A]",
}

PROVENANCE = {
    "cwru": {
        **_block_provenance("de", "[S] none at 0 hp; gravity acts on the masses"),
        **_block_provenance("fe", "[S] none at 0 hp; gravity acts on the masses"),
        "blocks.de.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 5 kHz",
        "blocks.fe.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 6 kHz",
        "operating.shaft_hz": "[S] 1797 rpm at 0 hp (data README)",
        **_OPERATING,
        **_LINKS,
    },
    "mfpt": {
        **_block_provenance("test", "[S] 100 lbf radial load (vload_3 records)"),
        **_block_provenance("support", "[A] none beyond gravity"),
        "blocks.test.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 4 kHz",
        "blocks.support.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 6 kHz",
        "operating.shaft_hz": "[S] 25 Hz (data README)",
        **_OPERATING,
        **_LINKS,
    },
}

RIGS = {"cwru": cwru_rig, "mfpt": mfpt_rig}

#: Default slot width 2x [m] by localized fault kind, from `_faults.KIND_TABLE`: race
#: faults take CWRU's 0.007 in EDM size; the rolling-element fault takes the seed's
#: 0.5 mm notch (s5), the paper's case. (Extended kinds: `FaultKind.default_width`.)
DEFAULT_FAULT_WIDTH = {k.name: k.width for k in KIND_TABLE.values() if k.width > 0}


#: Rigs with fitted parameters shipped as jaxgear/data/<name>_fitted.toml (regenerated by
#: ``python benchmarks/fit_cwru_rig.py``; report in docs/fit_cwru_rig.json).
FITTED = ("cwru",)


def rig(name: str = "unsw", *, fitted: bool = False) -> Rig:
    """A built-in rig by name: ``unsw`` (the 34-DOF gearbox), ``cwru`` or ``mfpt``.

    ``fitted=True`` (or the name ``cwru-fitted``): the rig with the parameters fitted
    to measured records (`FITTED`: CWRU, from ../shared/data), as a parameter file in
    the package (``jaxgear/data/cwru_fitted.toml``, `jaxgear._params.load_config`).
    """
    if name.endswith("-fitted"):
        name, fitted = name[: -len("-fitted")], True
    if fitted:
        if name not in FITTED:
            raise ParameterError(f"no fitted parameters for rig {name!r}; fitted: {FITTED}")
        from importlib.resources import files

        from ._params import load_config

        text = files("jaxgear").joinpath("data", f"{name}_fitted.toml").read_text("utf-8")
        return load_config(text, RIGS[name]())
    if name == "unsw":
        from ._unsw import unsw_rig

        return unsw_rig()
    try:
        return RIGS[name]()
    except KeyError:
        known = ", ".join(["unsw", *RIGS, *(f"{n}-fitted" for n in FITTED)])
        raise ParameterError(f"unknown rig {name!r}; known: {known}") from None
