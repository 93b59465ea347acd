"""The CWRU motor rig (Case Western Reserve University Bearing Data Center)."""

from __future__ import annotations

from .._model.components import pedestal_block
from .._model.rig import Operating, Rig
from .._physics.geometry import bearing
from ._common import LINKS, OPERATING, block_provenance, shaft_links

PROVENANCE = {
    **block_provenance("de", "[S] none at 0 hp; gravity acts on the masses"),
    **block_provenance("fe", "[S] none at 0 hp; gravity acts on the masses"),
    "blocks.de.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 5 kHz",
    "blocks.fe.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 6 kHz",
    "operating.shaft_hz": "[S] 1797 rpm at 0 hp (data README)",
    **OPERATING,
    **LINKS,
}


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
        links=shaft_links("de", "fe", 5e7, 50.0),
        operating=Operating(shaft_hz=1797.0 / 60.0),
        sensor="de.res_y",
    )
