"""Built-in rigs: the seed's UNSW gearbox and the CWRU and MFPT bearing rigs, with the
provenance of every parameter ([S] stated, [D] derived, [A] assumed)."""

from ._common import LBF as LBF
from ._cwru import cwru_rig as cwru_rig
from ._mfpt import mfpt_rig as mfpt_rig
from ._registry import DEFAULT_RIG as DEFAULT_RIG
from ._registry import RIGS as RIGS
from ._registry import RigEntry as RigEntry
from ._registry import rig as rig
from ._registry import rig_for_format as rig_for_format
from ._registry import rig_names as rig_names
from ._unsw import unsw_rig as unsw_rig
