"""jaxgear: differentiable simulation of gearbox and bearing vibration with faults."""

from importlib.metadata import PackageNotFoundError, version

from ._batch import simulate_batch as simulate_batch
from ._batch import stack_rigs as stack_rigs
from ._components import Dof as Dof
from ._components import PedestalBlock as PedestalBlock
from ._components import PointMass as PointMass
from ._components import Spring as Spring
from ._components import pedestal_block as pedestal_block
from ._contact import bearing_force as bearing_force
from ._contact import contact_loads as contact_loads
from ._contact import smooth_positive as smooth_positive
from ._dataset import BuildReport as BuildReport
from ._dataset import DatasetSpec as DatasetSpec
from ._dataset import SampleDataset as SampleDataset
from ._dataset import VerifyReport as VerifyReport
from ._dataset import build_dataset as build_dataset
from ._dataset import example_spec as example_dataset_spec
from ._dataset import generate_sample as generate_sample
from ._dataset import load_spec as load_dataset_spec
from ._dataset import open_dataset as open_dataset
from ._dataset import parse_spec as parse_dataset_spec
from ._dataset import sample_rig as sample_rig
from ._dataset import verify_dataset as verify_dataset
from ._diagnostics import Diagnosis as Diagnosis
from ._diagnostics import diagnose as diagnose
from ._errors import JaxgearError as JaxgearError
from ._errors import ParameterError as ParameterError
from ._errors import SimulationError as SimulationError
from ._excitation import Excitation as Excitation
from ._excitation import draw_excitation as draw_excitation
from ._faults import KIND_TABLE as KIND_TABLE
from ._faults import KINDS as FAULT_KINDS
from ._faults import ROUGHNESS_KNOTS as ROUGHNESS_KNOTS
from ._faults import FaultKind as FaultKind
from ._faults import LocalizedFault as LocalizedFault
from ._faults import combine as combine_faults
from ._faults import fault as fault
from ._faults import fault_depths as fault_depths
from ._geometry import BearingGeometry as BearingGeometry
from ._geometry import bearing as bearing
from ._geometry import catalogue as catalogue
from ._geometry import custom_bearing as custom_bearing
from ._geometry import hertz_kb as hertz_kb
from ._kinematics import FaultFrequencies as FaultFrequencies
from ._kinematics import fault_frequencies as fault_frequencies
from ._kurtogram import kurtogram as kurtogram
from ._kurtogram import spectral_kurtosis as spectral_kurtosis
from ._loaders import Recording as Recording
from ._loaders import load as load_recording
from ._model import Model as Model
from ._model import build_model as build_model
from ._params import FITTABLE as FITTABLE
from ._params import UNITS as UNITS
from ._params import fittable_paths as fittable_paths
from ._params import get_path as get_path
from ._params import set_path as set_path
from ._params import to_toml as to_toml
from ._params import with_fault as with_fault
from ._rig import Operating as Operating
from ._rig import Rig as Rig
from ._rig import assemble as assemble
from ._rig import dof_index as dof_index
from ._rig import dof_table as dof_table
from ._rig import resonance_hz as resonance_hz
from ._rig import validate_rig as validate_rig
from ._rigs import DEFAULT_FAULT_WIDTH as DEFAULT_FAULT_WIDTH
from ._rigs import rig as rig
from ._simulate import DEFAULT_DT as DEFAULT_DT
from ._simulate import DEFAULT_SETTLE as DEFAULT_SETTLE
from ._simulate import Plan as Plan
from ._simulate import Signal as Signal
from ._simulate import decimate as decimate
from ._simulate import draw_slips as draw_slips
from ._simulate import equilibrium as equilibrium
from ._simulate import load_zone_angle as load_zone_angle
from ._simulate import make_plan as make_plan
from ._simulate import simulate as simulate
from ._simulate import static_equilibrium as static_equilibrium
from ._simulate import trajectory as trajectory
from ._simulate import vector_field as vector_field
from ._slip import KNOTS_PER_REV as KNOTS_PER_REV
from ._solver import RK4 as RK4
from ._spectra import bandpass as bandpass
from ._spectra import line_db as line_db
from ._spectra import squared_envelope_spectrum as squared_envelope_spectrum
from ._spectra import welch_psd as welch_psd
from ._xla import recommended_xla_flags as recommended_xla_flags
from ._xla import use_recommended_xla_flags as use_recommended_xla_flags
from ._xla import xla_flags_active as xla_flags_active

try:
    __version__ = version("jaxgear")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.1.0.dev0"
