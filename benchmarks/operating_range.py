"""Operating-range sweep: which points of each rig's documented range solve, and why not.

For each built-in rig, one compiled program (``jax.vmap`` of `jaxgear.trajectory` over a
stacked batch) runs every combination of

- shaft speed and load over the rig's documented range (`RANGES`, also printed by
  ``jaxgear params``... see README "Operating range"),
- every fault kind on the sensor's bearing at the smallest and largest documented size,
- each fittable parameter at 1/10 and 10x its nominal value (one at a time, at the
  nominal speed and load, healthy),

and reports the points whose equilibrium or solve failed, with the failure's kind
(``equilibrium``: Newton did not converge; ``solve``: non-finite or diverged).

    python benchmarks/operating_range.py [--rig unsw] [--duration 0.02] [--json OUT]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import jaxgear as jg

jg.use_recommended_xla_flags()

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

#: The documented operating range of each built-in rig: shaft speed [Hz], load [N m]
#: (the gear rig's output torque; the single-shaft rigs have no load parameter), and
#: fault sizes [m] (slot widths; extended faults: arc lengths).
RANGES = {
    "unsw": {"speed": (2.0, 20.0), "load": (10.0, 400.0), "width": (0.1e-3, 2.0e-3)},
    "cwru": {"speed": (20.0, 40.0), "load": None, "width": (0.1778e-3, 0.7112e-3)},
    "mfpt": {"speed": (10.0, 40.0), "load": None, "width": (0.1e-3, 1.0e-3)},
}
KINDS = ("none", "outer", "inner", "ball", "extended_outer", "extended_inner")


def _faulted(rig, block, kind, width):
    if kind.startswith("extended"):
        return jg.with_fault(rig, block, jg.fault(kind, 8 * width, seed=1))
    return jg.with_fault(rig, block, jg.fault(kind, width))


def cases(name: str):
    """(label, rig) of every point of the sweep."""
    base = jg.rig(name)
    block = base.sensor.split(".")[0]
    r = RANGES[name]
    speeds = np.linspace(*r["speed"], 3)
    loads = [None] if r["load"] is None else np.geomspace(*r["load"], 3)
    out = []
    for kind, width, speed, load in itertools.product(KINDS, r["width"], speeds, loads):
        rig = _faulted(base, block, kind, width)
        rig = eqx.tree_at(lambda x: x.operating.shaft_hz, rig, jnp.asarray(speed))
        if load is not None:
            rig = eqx.tree_at(lambda x: x.operating.load_torque, rig, jnp.asarray(load))
        label = f"{kind} {width * 1e3:.3g} mm, {speed:.3g} Hz" + (
            "" if load is None else f", {load:.3g} N m"
        )
        out.append((label, rig))
    healthy = _faulted(base, block, "none", r["width"][0])
    for path in jg.fittable_paths(base):
        for factor in (0.1, 10.0):
            value = jg.get_path(healthy, path)
            out.append((f"{path} x{factor:g}", jg.set_path(healthy, path, value * factor)))
    return out


def sweep(name: str, duration: float, fs: float) -> dict:
    points = cases(name)
    labels, rigs = zip(*points)
    stacked = jg.stack_rigs(rigs)
    plan, dt = jg.make_plan(duration, fs, settle=0.01, channels=(rigs[0].sensor,))

    @jax.jit
    def run(rigs, key):
        def one(rig):
            model = jg.build_model(rig, jg.draw_slips(rig, key))
            _, eq_ok = jg.equilibrium(model)
            acc, ok = jg.trajectory(rig, key, dt, plan)
            return eq_ok, ok

        return jax.vmap(one)(rigs)

    t0, c0 = time.perf_counter(), time.process_time()
    eq_ok, ok = (np.asarray(x) for x in run(stacked, jax.random.key(0)))
    failures = [
        {"point": lab, "why": "equilibrium" if not e else "solve"}
        for lab, e, o in zip(labels, eq_ok, ok)
        if not o
    ]
    return {
        "rig": name,
        "range": RANGES[name],
        "points": len(labels),
        "failed": len(failures),
        "failures": failures,
        "duration_s": duration,
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rig", action="append", choices=sorted(RANGES), help="default: all")
    p.add_argument("--duration", type=float, default=0.02, help="recorded seconds (0.02)")
    p.add_argument("--json", help="also write the JSON here")
    a = p.parse_args(argv)
    doc = {"sweeps": []}
    for name in a.rig or sorted(RANGES):
        fs = 48000.0 if name == "unsw" else 12000.0
        print(f"sweeping {name}...", file=sys.stderr, flush=True)
        doc["sweeps"].append(sweep(name, a.duration, fs))
    text = json.dumps(doc, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    return 0 if all(s["failed"] == 0 for s in doc["sweeps"]) else 1


if __name__ == "__main__":
    sys.exit(main())
