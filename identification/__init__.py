"""Parameter identification: fit a jaxgear rig's damping and stiffness to measured spectra.

target = make_target(measured, fs, band=(500, 20000))
space = param_space(rig, ["blocks.de.res_k", "blocks.de.res_c"])
result = fit(rig, target, space=space, method="lm")
result.report()           # fitted values, std (Gauss-Newton sandwich), identifiability

Several records sharing the structure (a healthy one and one of a known fault), the
fault's slot width fitted too::

    rigs = [rig, jaxgear.with_fault(rig, "de", jaxgear.fault("inner", 0.18e-3))]
    space = param_space(rigs, ["blocks.de.res_k", "blocks.de.fault.width"])
    result = fit(rigs, [target_healthy, target_inner], space=space)

Both accelerometers of one record (each read at its own block's sensor, from one
simulation)::

    t_de = make_target(x_de, fs, channel="de.res_y")
    t_fe = make_target(x_fe, fs, channel="fe.res_y")
    result = fit(rig, [(t_de, t_fe)], space=param_space(rig))

Sensor modes refitted after a fit as a linear post-filter (one simulation, no
simulation in the loop; `fit_modes`), 12 on each channel's block at the fitted level::

    modes = fit_modes(result.rig, [(t_de, t_fe)], 12, fit_level=False)
    modes.report()            # modes, misfit per channel, modes at a bound
"""

from jaxgear import FITTABLE as FITTABLE
from jaxgear import fittable_paths as fittable_paths

from ._excite import calibrate_excitation as calibrate_excitation
from ._excite import with_excitation as with_excitation
from ._fit import fit as fit
from ._losses import SpectralTarget as SpectralTarget
from ._losses import log_psd_distance as log_psd_distance
from ._losses import loss as loss
from ._losses import make_target as make_target
from ._losses import residuals as residuals
from ._modefit import ModeFit as ModeFit
from ._modefit import fit_modes as fit_modes
from ._modes import add_modes as add_modes
from ._plot import plot_fit as plot_fit
from ._result import IDENTIFIED_STD as IDENTIFIED_STD
from ._result import FitResult as FitResult
from ._result import identified_below as identified_below
from ._space import ParamSpace as ParamSpace
from ._space import param_space as param_space
