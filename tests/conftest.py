"""Test configuration: jaxgear's XLA loop setting, float64 and strict dtype promotion
(the library sets none of them on import), one persistent compilation cache for the
whole run, and the number of test processes."""

import os
import pathlib
import tempfile

import pytest

# JAX's persistent compilation cache, shared by every process of the run: the test
# processes (pytest-xdist), the notebooks' kernels and the `jaxgear` subprocesses read
# these variables, so a program that two of them build is compiled once. Programs that
# compile in under a second are not stored. The cache is keyed on the program, the
# XLA flags and the jax version, so a stale entry is never used; JAXGEAR_TEST_CACHE=0
# turns it off (every program compiled in every process).
if os.environ.get("JAXGEAR_TEST_CACHE", "1") != "0":
    _cache = os.environ.setdefault(
        "JAX_COMPILATION_CACHE_DIR",
        os.path.join(tempfile.gettempdir(), f"jaxgear-test-xla-{os.getuid()}"),
    )
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    os.environ.setdefault("JAXGEAR_CACHE_DIR", _cache)  # the CLI's own cache setting

import jaxgear  # noqa: E402

# one compiled loop on the CPU (set before JAX's first computation; jaxgear/_xla.py)
jaxgear.use_recommended_xla_flags()


import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
if os.environ.get("JAXGEAR_TEST_CACHE", "1") != "0":  # (jax read the variables on import too)
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"


def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject's addopts): one test process per core, at most 2. Each
    holds its compiled programs (a few GB at the end of the run), and the suite's
    longest items (notebooks, the UNSW fixtures) leave little to gain beyond 2."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


@pytest.fixture(scope="session")
def data_dir():
    """../shared/data beside the repository; absent data is a failure, never a skip."""
    assert DATA.is_dir(), f"measured data not found at {DATA}"
    return DATA


#: Files in decreasing order of their time in a full run (--durations=0, session 13's run on
#: 2 cores, an empty compilation cache): each test process takes the longest file left, so
#: the two finish together instead of one running a long file at the end while the
#: other idles. Files not named keep their order, after these. xdist keeps this order
#: only with ``--no-loadscope-reorder`` (pyproject's addopts); by default it sorts whole
#: files by their number of tests, which put the one-test notebooks and the UNSW fit
#: last (170 s of one process idle at the end, measured).
_LONG_FIRST = (
    "test_identification.py",  # 152 s
    "test_unsw.py",  # 106 s
    "test_dataset.py",  # 82 s
    "03_fit_to_a_test_rig.ipynb",  # 74 s
    "test_simulate.py",  # 71 s
    "test_speed.py",  # 66 s
    "test_identification_multi.py",  # 64 s
    "test_identification_unsw.py",  # 61 s
    "02_fault_types_and_sizes.ipynb",  # 61 s
    "test_sensor_modes.py",  # 59 s
    "test_sim2real.py",  # 46 s
    "test_fault_size_from_lines.py",  # 36 s
    "04_monte_carlo_dataset.ipynb",  # 42 s
    "test_readme_examples.py",  # 35 s
    "01_paper_ball_fault.ipynb",  # 34 s
    "test_diagnostics.py",  # 34 s
    "test_reference.py",  # 33 s
    "test_identification_channels.py",  # 32 s
    "test_model.py",  # 31 s
    "test_unsw_linear.py",  # 21 s
    "05_sim_to_real.ipynb",  # 21 s
    "06_run_up.ipynb",  # 21 s
    "test_predict_cwru_faults.py",  # 15 s
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
