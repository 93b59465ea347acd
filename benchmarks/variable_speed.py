"""Issue 17's variable-speed targets on the UNSW rig: a run-up with an inner-race fault
and a sinusoidal speed fluctuation with an outer-race fault.

For each case: simulate (the tacho comes with the signal), diagnose in orders from
the tacho (`jaxgear.diagnostics.diagnose_orders`), and, beside it, the time-domain
verdict (`jaxgear.diagnose`) and the plain SES level at the mean speed's fault line,
which the changing speed smears. Prints JSON (``--json OUT`` also writes it).

    python benchmarks/variable_speed.py --json docs/variable_speed.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import jaxgear as jg

jg.use_recommended_xla_flags()

import jax  # noqa: E402

from jaxgear import diagnostics as dg  # noqa: E402

BLOCK = "out_a"
FS = 48000.0
CASES = {  # name: (fault kind, speed profile: (shaft_hz, SpeedProfile))
    "run-up 5->15 Hz over 2 s, inner-race fault": ("inner", lambda: jg.ramp(5.0, 15.0, 2.0)),
    "10 Hz +-10 % at 1 Hz, outer-race fault": ("outer", lambda: jg.sine_speed(10.0, 0.1, 1.0)),
}
LINE = {"inner": "bpfi", "outer": "bpfo"}


def run(name, kind, profile, duration, width, seed):
    base = jg.rig("unsw")
    angle = jg.load_zone_angle(base, BLOCK) if kind == "outer" else None
    rig = jg.with_speed(jg.with_fault(base, BLOCK, jg.fault(kind, width, angle=angle)), *profile())
    t0 = time.perf_counter()
    sig = jg.simulate(rig, duration=duration, fs=FS, seed=seed)
    wall = time.perf_counter() - t0
    geom = rig.blocks[BLOCK].geometry
    angle, keep = dg.angle_from_channel(sig.tacho, FS, sig.accel.shape[0])  # the pulses' span
    x = sig.accel[keep]
    od = dg.diagnose_orders(x, FS, geom, angle)
    key = LINE[kind]
    mean_hz = od.speed["mean_hz"]
    td = jg.diagnose(x, FS, geom, mean_hz, estimate_speed=False)
    f, ses = jg.squared_envelope_spectrum(x, FS, od.band_hz)
    plain_db, _ = jg.line_db(f, np.asarray(ses), od.fault_orders[key] * mean_hz, tol_bins=2)
    names = {1: key, 2: f"2x{key}", 3: f"3x{key}"}
    harmonics = {h: od.lines[k]["db"] for h, k in names.items() if k in od.lines}
    return {
        "case": name,
        "fault": kind,
        "duration_s": duration,
        "simulate_wall_s": round(wall, 1),
        "speed_hz": od.speed,
        "order_verdict": od.verdict,
        "order_confidence": od.confidence,
        "order_margin_db": od.margin_db,
        "fault_order": od.fault_orders[key],
        "order_ses_db_by_harmonic": harmonics,
        "band_hz": od.band_hz,
        "time_verdict_at_mean_speed": td.verdict,
        "plain_ses_db_at_mean_speed_line": round(float(plain_db), 1),
        "target_met": od.verdict == kind and min(harmonics.values(), default=-99) >= 10.0,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="record length [s] (default 2)")
    p.add_argument("--width", type=float, default=0.5e-3, help="fault slot width [m]")
    p.add_argument("--seed", type=int, default=0, help="slip seed")
    p.add_argument("--json", help="also write the JSON here")
    a = p.parse_args(argv)
    with jax.enable_x64(True):
        rows = [run(n, k, prof, a.duration, a.width, a.seed) for n, (k, prof) in CASES.items()]
    out = {"benchmark": "variable_speed", "rig": "unsw", "fs": FS, "cases": rows}
    text = json.dumps(out, indent=1, default=float)
    print(text)
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
