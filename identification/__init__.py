"""identification: fitting jaxgear models to measured recordings (built on jaxgear).

Parameter identification (losses on spectra, optax fits, uncertainty) lands with the
identification issue; for now this package only names the parameters a fit may train.
"""

from jaxgear._params import FITTABLE as FITTABLE
