"""XLA settings that make a simulation one compiled loop on the CPU.

By default XLA:CPU runs the body of a ``while``/``scan`` loop as separate kernels,
dispatched on every step (about 0.1 us each), and spreads them over the free cores:
a fixed-step simulation is then bound by dispatch, not arithmetic. Raising one
threshold, ``xla_cpu_small_while_loop_byte_threshold``, compiles the whole loop into
one native function; on jaxlib >= 0.8, batched (vmapped) loops also need the YNN
fusion off (``--xla_cpu_experimental_ynn_fusion_type=``), or their batched matrix
products keep the loop apart. Measured on the UNSW paper case: 75 -> 6.8 us of CPU
per step for the same program (docs/perf.md).

XLA reads ``XLA_FLAGS`` once, when JAX first creates its CPU backend (the first
array or compilation, not ``import jax``). The library never changes it on import:
the ``jaxgear`` command, the tests, the benchmarks and the notebooks call
`use_recommended_xla_flags` first; library users either do the same or export

    XLA_FLAGS="$(python -c 'import jaxgear; print(jaxgear.recommended_xla_flags())')"

On jaxlib 0.8-0.10 a third flag, ``--xla_cpu_use_fusion_emitters=false``, compiles
with XLA's older loop emitters: our programs (many small elementwise ops in one loop)
compile 15-20 % faster and run as fast (jaxlib 0.10.2, fresh processes on 2 cores,
alternating, medians of 3: CWRU simulate 0.2 s with its compile 6.2 -> 5.2 s, a
two-step CWRU fit 23.2 -> 18.8 s; steady UNSW runs 1.17 / 1.15 vs 1.17 / 1.82 s, the
last an outlier; docs/perf.md, stop 27). Results differ in the last bits, within 1e-13
of the peak. It is left out of later jaxlib versions, where it has not been checked:
XLA aborts on a flag it does not know. A user's own
``--xla_cpu_use_fusion_emitters=true`` in XLA_FLAGS is kept (the way to opt out).

On a GPU the flags are harmless (they apply to the CPU backend only).
"""

from __future__ import annotations

import os
import warnings

_THRESHOLD = "xla_cpu_small_while_loop_byte_threshold=1000000000"
_YNN_OFF = "--xla_cpu_experimental_ynn_fusion_type="
_EMITTERS = "--xla_cpu_use_fusion_emitters"
_EMITTERS_OFF = f"{_EMITTERS}=false"
#: jaxlib versions (major, minor) known to have the emitters flag (module docstring).
_EMITTERS_FLAG_VERSIONS = ((0, 8), (0, 10))
#: Environment variable that, set to 0, keeps `use_recommended_xla_flags` from acting.
ENV_OPT_OUT = "JAXGEAR_XLA_FLAGS"


def _jaxlib_version() -> tuple[int, ...]:
    from importlib.metadata import version

    try:
        return tuple(int(p) for p in version("jaxlib").split(".")[:2])
    except Exception:  # pragma: no cover - jaxlib always has a version
        return (0, 0)


def recommended_xla_flags() -> str:
    """The ``XLA_FLAGS`` entries jaxgear recommends on the CPU (a string to export).

    The YNN entry is included only on jaxlib >= 0.8, the emitters entry only on
    jaxlib 0.8-0.10: XLA aborts on a flag it does not know.
    """
    flags = [f"--xla_backend_extra_options={_THRESHOLD}"]
    version = _jaxlib_version()
    if version >= (0, 8):
        flags.append(_YNN_OFF)
    lo, hi = _EMITTERS_FLAG_VERSIONS
    if lo <= version[:2] <= hi:
        flags.append(_EMITTERS_OFF)
    return " ".join(flags)


def _merge(current: str) -> str:
    """``current`` XLA_FLAGS with the recommended entries added (others kept)."""
    parts = current.split()
    out = []
    have_threshold = False
    for p in parts:
        if p.startswith("--xla_backend_extra_options="):
            opts = p.split("=", 1)[1]
            if "xla_cpu_small_while_loop_byte_threshold" not in opts:
                opts = f"{opts},{_THRESHOLD}" if opts else _THRESHOLD
            p = f"--xla_backend_extra_options={opts}"
            have_threshold = True
        out.append(p)
    if not have_threshold:
        out.append(f"--xla_backend_extra_options={_THRESHOLD}")
    recommended = recommended_xla_flags().split()
    for flag in (_YNN_OFF, _EMITTERS_OFF):  # added unless the user set them
        name = flag.split("=", 1)[0]
        if flag in recommended and not any(p.split("=", 1)[0] == name for p in parts):
            out.append(flag)
    return " ".join(out)


def xla_flags_active() -> bool:
    """True if the loop setting is in ``XLA_FLAGS`` (what the backend was or will be
    created with, if it was set before JAX's first computation)."""
    return "xla_cpu_small_while_loop_byte_threshold" in os.environ.get("XLA_FLAGS", "")


def result_settings() -> str:
    """The XLA settings of this process that can change a simulation's last bits, as
    XLA_FLAGS states them: the loop threshold (on/off) and the fusion emitters (the
    value given, or ``default``). A dataset store records them so that ``--resume``
    does not mix two settings in one store."""
    emitters = "default"
    for p in os.environ.get("XLA_FLAGS", "").split():
        name, _, value = p.partition("=")
        if name == _EMITTERS:
            emitters = value or "true"
    threshold = "on" if xla_flags_active() else "off"
    return f"loop_threshold={threshold} fusion_emitters={emitters}"


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except Exception:  # pragma: no cover - private JAX layout changed
        return False


def use_recommended_xla_flags() -> bool:
    """Add `recommended_xla_flags` to ``XLA_FLAGS`` if JAX has not started its backend.

    Call it before JAX's first computation (``import jax`` is fine). Entries the user
    set (e.g. ``--xla_cpu_use_fusion_emitters=true``, the newer emitters) are kept;
    missing ones are added, also to an XLA_FLAGS exported from an older
    `recommended_xla_flags`. Does nothing if ``JAXGEAR_XLA_FLAGS=0``. Returns whether
    the loop setting is in force; warns if the backend had already started without it
    (the flags then take effect only in a new process).
    """
    if os.environ.get(ENV_OPT_OUT, "1") == "0":
        return xla_flags_active()
    if _backend_started():
        if xla_flags_active():
            return True
        warnings.warn(
            "JAX's backend is already running without jaxgear's loop setting; simulations "
            "run about 10x slower on the CPU. Call jaxgear.use_recommended_xla_flags() "
            "before the first JAX computation, or export XLA_FLAGS (see "
            "jaxgear.recommended_xla_flags()).",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    os.environ["XLA_FLAGS"] = _merge(os.environ.get("XLA_FLAGS", ""))
    return True
