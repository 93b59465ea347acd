"""Two checks of the CWRU rig's path to its sensor, against the measured records.

    python benchmarks/sensor_path_checks.py --data ../shared/data
        [--json docs/sensor_path_checks.json]

``background_floor``: Welch levels (nperseg 1024, dB re 1 (m/s^2)^2/Hz) in bands from 3
to 6 kHz at 12 kHz, of the measured drive-end records (97 decimated from 48 kHz with an
anti-alias FIR, 105, 130, 209, 234) and of the shipped rig (`cwru-fitted`, 1 s, slip
seed 3, healthy and with the 0.007 in outer-race slot at the load zone's centre): without
its background, as simulated (the background seen through the anti-alias filter), and
with the same draw added unfiltered, as the simulator did before (`background_noise`
without ``response``). It shows the measured records' roll-off near the Nyquist
frequency, which the bearing path shares and an unfiltered background does not.

``clock_3``: why the rig reads no lines from an outer-race slot at 3 o'clock (record
148, 48 kHz, reads outer): the ball there carries a share of the bottom ball's static
load (`jaxgear.static_load_share`) that is about 0 at the rig's zero clearance [A] and
large under a preload; and the 0.007 in slot at 3 o'clock (1 s at 48 kHz, slip seed 5)
read by `jaxgear.diagnose` on the sensor (``de.res_y``, vertical) and on the horizontal
DOFs (``de.ped_x``, ``de.shaft_x``), at clearance 0 and -2 um.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))  # the predictions' report writer
from predict_cwru_faults import write_report  # noqa: E402

EDGES_HZ = (3000, 3500, 4000, 4500, 5000, 5250, 5500, 5750, 5900, 6000)
RECORDS = {
    "97": "normal_0_97.mat",
    "105": "12k_Drive_End_IR007_0_105.mat",
    "130": "12k_Drive_End_OR007@6_0_130.mat",
    "209": "12k_Drive_End_IR021_0_209.mat",
    "234": "12k_Drive_End_OR021@6_0_234.mat",
}
SLOT_M = 0.007 * 25.4e-3


def band_levels(x, fs: float) -> list[float]:
    """Mean Welch PSD [dB] in each band of `EDGES_HZ`."""
    import scipy.signal

    f, p = scipy.signal.welch(np.asarray(x), fs, nperseg=1024)
    return [
        round(float(10 * np.log10(np.mean(p[(f >= lo) & (f < hi)]))), 1)
        for lo, hi in zip(EDGES_HZ[:-1], EDGES_HZ[1:])
    ]


def background_floor(data: pathlib.Path) -> dict:
    import jax
    import scipy.signal

    import jaxgear as jg

    fs = 12000.0
    out = {"bands_hz": [[lo, hi] for lo, hi in zip(EDGES_HZ[:-1], EDGES_HZ[1:])], "measured": {}}
    for n, file in RECORDS.items():
        rec = jg.load_recording(data / "cwru" / file, channel="DE")
        x = rec.accel
        if rec.fs != fs:
            x = scipy.signal.decimate(x, int(round(rec.fs / fs)), ftype="fir")
        out["measured"][n] = band_levels(x, fs)
    rig = jg.set_path(jg.rig("cwru", fitted=True), "operating.shaft_hz", 29.95)
    outer = jg.with_fault(rig, "de", jg.fault("outer", SLOT_M, angle=jg.load_zone_angle(rig, "de")))
    out["simulated"] = {}
    for name, r in (("healthy", rig), ("outer", outer)):
        bare = jg.with_background(r, "de", {})
        s_bg = jg.simulate(r, duration=1.0, fs=fs, dt=6e-6, seed=3)
        s_bare = jg.simulate(bare, duration=1.0, fs=fs, dt=6e-6, seed=3)
        # the simulator's own draw for seed 3 (its key, as in `trajectory`), unfiltered
        key = jax.random.fold_in(jax.random.fold_in(jax.random.key(3), jg.BACKGROUND_STREAM),
                                 list(r.blocks).index("de"))  # fmt: skip
        terms = r.blocks["de"].background
        with jax.enable_x64(True):
            raw = np.asarray(jg.background_noise(key, s_bare.accel.size, fs, terms))
        out["simulated"][name] = {
            "without_background": band_levels(s_bare.accel, fs),
            "as_simulated": band_levels(s_bg.accel, fs),
            "background_unfiltered": band_levels(np.asarray(s_bare.accel) + raw, fs),
        }
    return out


def clock_3() -> dict:
    import jaxgear as jg

    base = jg.set_path(jg.rig("cwru", fitted=True), "operating.shaft_hz", 29.95)
    out = {}
    for clearance_um in (0.0, -2.0):
        r = jg.set_path(base, "blocks.de.geometry.clearance", clearance_um * 1e-6)
        share = jg.static_load_share(r, "de", jg.clock_angle(3))
        r = jg.with_fault(r, "de", jg.fault("outer", SLOT_M, angle=jg.clock_angle(3)))
        chans = ("de.ped_x", "de.shaft_x")
        sig = jg.simulate(r, duration=1.0, fs=48000.0, dt=6e-6, seed=5, channels=chans)
        reads = {}
        for c, x in (("de.res_y", sig.accel), *((c, sig.channels[c]) for c in chans)):
            d = jg.diagnose(np.asarray(x), 48000.0, r.blocks["de"].geometry, 29.95)
            reads[c] = {"verdict": d.verdict, "outer_db": round(float(d.scores["outer"]), 1),
                        "band_hz": list(d.band_hz)}  # fmt: skip
        out[f"{clearance_um:g} um"] = {"load_share_at_3": round(float(share), 3), "reads": reads}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--json", default=None, help="write the report here too")
    a = ap.parse_args(argv)

    import jaxgear as jg

    jg.use_recommended_xla_flags()
    import jax

    jax.config.update("jax_enable_x64", True)
    t0 = time.perf_counter()
    out = {
        "command": "python benchmarks/sensor_path_checks.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "background_floor": background_floor(pathlib.Path(a.data)),
        "clock_3": clock_3(),
    }
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    write_report(out, a.json)
    return out


if __name__ == "__main__":
    main()
