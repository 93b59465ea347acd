"""Envelope-spectrum line levels of simulated faults (dB above the local SES median).

For each fault case of a rig, the squared envelope spectrum of the band around the
sensor's bearing resonance and the level of FTF, BPFO, BPFI, BSF and 2xBSF. Prints JSON.

    python benchmarks/fault_lines.py [--rig cwru] [--duration 1.0]
"""

from __future__ import annotations

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxgear as jg  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rig", default="cwru")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=48000.0)
    a = ap.parse_args()
    base = jg.rig(a.rig)
    block = base.sensor.split(".")[0]
    zone = jg.load_zone_angle(base, block)
    w = jg.DEFAULT_FAULT_WIDTH
    cases = {
        "none": jg.fault("none"),
        "outer": jg.fault("outer", w["outer"], angle=zone),
        "inner": jg.fault("inner", w["inner"]),
        "ball": jg.fault("ball", w["ball"]),
        "ball_equal_depths": jg.fault("ball", w["ball"], equal_depths=True),
    }
    rigs = [jg.with_fault(base, block, f) for f in cases.values()]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *rigs)
    plan, dt = jg.make_plan(a.duration, a.fs, channels=(base.sensor,))
    run = eqx.filter_jit(eqx.filter_vmap(lambda r: jg.trajectory(r, jax.random.key(0), dt, plan)))
    acc, ok = run(stacked)
    fr = float(jg.resonance_hz(base.blocks[block]))
    band = (0.8 * fr, min(1.2 * fr, 0.45 * a.fs))
    freqs = jg.fault_frequencies(base.blocks[block].geometry, base.operating.shaft_hz).as_dict()
    out = {
        "rig": a.rig,
        "duration_s": a.duration,
        "band_hz": band,
        "frequencies_hz": freqs,
        "cases": {},
    }
    for (name, _), x, good in zip(cases.items(), np.asarray(acc[..., 0]), np.asarray(ok)):
        f, s = jg.squared_envelope_spectrum(x, a.fs, band)
        out["cases"][name] = {
            "ok": bool(good),
            "rms": float(x.std()),
            "db": {k: round(jg.line_db(f, s, v)[0], 1) for k, v in freqs.items() if k != "shaft"},
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
