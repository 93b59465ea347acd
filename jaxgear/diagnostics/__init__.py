"""Signal processing and bearing diagnostics: recordings, PSD, spectral kurtosis and the
fast kurtogram, the squared envelope spectrum, the fault verdict, and figures.

Runs on measured and simulated signals alike (NumPy/SciPy; no simulation needed).
"""

from ._cwru import CWRU_ALIASES as CWRU_ALIASES
from ._cwru import CWRU_LOAD_RPM as CWRU_LOAD_RPM
from ._cwru import CWRU_RECORDS as CWRU_RECORDS
from ._cwru import CWRURecord as CWRURecord
from ._cwru import cwru_label as cwru_label
from ._cwru import cwru_record as cwru_record
from ._cwru import cwru_record_from_name as cwru_record_from_name
from ._evidence import family_evidence as family_evidence
from ._kurtogram import Kurtogram as Kurtogram
from ._kurtogram import envelope_kurtosis as envelope_kurtosis
from ._kurtogram import kurtogram as kurtogram
from ._kurtogram import spectral_kurtosis as spectral_kurtosis
from ._kurtogram import spectrogram as spectrogram
from ._loaders import STANDARD_GRAVITY as STANDARD_GRAVITY
from ._loaders import UNITS_TO_SI as UNITS_TO_SI
from ._loaders import Recording as Recording
from ._loaders import load as load
from ._order_verdict import MIN_REVS as MIN_REVS
from ._order_verdict import OrderDiagnosis as OrderDiagnosis
from ._order_verdict import angle_from_channel as angle_from_channel
from ._order_verdict import diagnose_orders as diagnose_orders
from ._order_verdict import rising_edges as rising_edges
from ._orders import angle_from_speed as angle_from_speed
from ._orders import angle_from_tacho as angle_from_tacho
from ._orders import order_envelope_spectrum as order_envelope_spectrum
from ._orders import order_map as order_map
from ._orders import order_spectrum as order_spectrum
from ._orders import order_track as order_track
from ._orders import peak_order as peak_order
from ._orders import track_speed as track_speed
from ._plot import plot_diagnosis as plot_diagnosis
from ._plot import plot_psd_comparison as plot_psd_comparison
from ._plot import plot_signal as plot_signal
from ._separation import remove_discrete as remove_discrete
from ._spectra import bandpass as bandpass
from ._spectra import line_db as line_db
from ._spectra import squared_envelope_spectrum as squared_envelope_spectrum
from ._spectra import welch_psd as welch_psd
from ._speed import CWRU_SPEED_RANGE_RPM as CWRU_SPEED_RANGE_RPM
from ._speed import estimate_speed_range as estimate_speed_range
from ._verdict import ALL_ROUTES as ALL_ROUTES
from ._verdict import FAMILIES as FAMILIES
from ._verdict import ROUTES as ROUTES
from ._verdict import Diagnosis as Diagnosis
from ._verdict import check_record as check_record
from ._verdict import diagnose as diagnose
from ._verdict import estimate_shaft_speed as estimate_shaft_speed
from ._verdict import prewhiten as prewhiten
from ._verdict import score_lines as score_lines
