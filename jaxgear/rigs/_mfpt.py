"""The MFPT bearing rig (Society for Machinery Failure Prevention Technology data set)."""

from __future__ import annotations

from .._model.components import pedestal_block
from .._model.rig import Operating, Rig
from .._physics.geometry import bearing
from ._common import LBF, LINKS, OPERATING, block_provenance, shaft_links

PROVENANCE = {
    **block_provenance("test", "[S] 100 lbf radial load (vload_3 records)"),
    **block_provenance("support", "[A] none beyond gravity"),
    "blocks.test.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 4 kHz",
    "blocks.support.res_k": "[D] m_r (2 pi f_r)^2 from [A] f_r = 6 kHz",
    "operating.shaft_hz": "[S] 25 Hz (data README)",
    **OPERATING,
    **LINKS,
}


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
        links=shaft_links("test", "support", 5e7, 50.0),
        operating=Operating(shaft_hz=25.0),
        sensor="test.res_y",
    )
