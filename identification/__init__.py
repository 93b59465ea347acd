"""Parameter identification: fit a jaxgear rig's damping and stiffness to measured spectra.

target = make_target(measured, fs, band=(500, 20000))
space = param_space(rig, ["blocks.de.res_k", "blocks.de.res_c"])
result = fit(rig, target, space=space, method="lm")
result.report()           # fitted values, Laplace std, identifiability
"""

from jaxgear._params import FITTABLE as FITTABLE
from jaxgear._params import fittable_paths as fittable_paths

from ._fit import FitResult as FitResult
from ._fit import fit as fit
from ._losses import SpectralTarget as SpectralTarget
from ._losses import log_psd_distance as log_psd_distance
from ._losses import loss as loss
from ._losses import make_target as make_target
from ._losses import residuals as residuals
from ._space import ParamSpace as ParamSpace
from ._space import param_space as param_space
