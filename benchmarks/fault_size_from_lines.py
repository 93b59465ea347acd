"""Can a fault's size be read from its envelope lines? An inversion of the family score
on the CWRU records of known size (issue 14's fault-size target).

    python benchmarks/fault_size_from_lines.py --data ../shared/data [--rig cwru-fitted | FILE]
        [--records 105,130,197,209,234,148] [--widths-mm 0.05,...] [--seeds 5,6,7]
        [--duration 1.0] [--dt 6e-6] [--tol-db 6] [--json docs/fault_size_cwru.json]

For each record, its known fault (kind, EDM size and clock position from the file's CWRU
metadata, the slot placed as `predict_cwru_faults.py` places it: at 6 o'clock the load
zone's centre) is simulated on the rig at the record's speed for every slot width of
``--widths-mm`` and every slip seed (one vmapped program per seed), and each simulation
is read by `jaxgear.diagnose` as the measured record is. The family score (the fault
family's envelope-line level in dB above the local median; at equal length, as in
`predict_cwru_faults.py`: the measured one is the median over the record's disjoint
pieces of ``--duration`` seconds) against the width is the rig's **score curve**, the
median over the seeds.

The inversion reads the measured score off that curve:

* ``crossings_mm``: the widths where the curve (linear in log width between the grid
  points) equals the measured score. One crossing is an estimate, unique within the
  grid only (``curve_monotone`` says whether the curve rises over the whole grid; where
  it falls again, a wider grid may cross again); none (the record stands above or
  below the whole curve) or several is not.
* ``consistent_mm``: the widths whose simulated score lies within ``--tol-db`` of the
  measured one ([A]: 6 dB, issue 14's tolerance for a predicted family score), as
  intervals: what the score says of the size if the rig's score is right to that
  tolerance (``consistent_reaches_grid_ends``: whether the first and last interval end
  at the grid's ends, where they may go on). ``truth_in_consistent`` says whether the
  EDM size is among them.
* ``bootstrap``: the single crossing over 1000 resamples of the seeds (the curve) and of
  the measured pieces: the fraction of resamples with exactly one crossing, and its
  16th / 50th / 84th percentiles. It is the statistical spread only, not the model's
  error, which the records of other sizes measure.

The records default to the drive-end ones of SKF 6205 bearings at 0 hp whose faults
are on a race: 105, 209 (inner, 0.007 and 0.021 in), 130, 197, 234 (outer at 6 o'clock,
0.007, 0.014 and 0.021 in) at 12 kHz, and 148 (outer at 3 o'clock, 0.007 in) at 48 kHz.
The 0.028 in record 3001 is left out: its NTN bearing's geometry is not known.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))  # the predictions' record helpers
from predict_cwru_faults import (  # noqa: E402
    faulted,
    known_fault,
    load_rig,
    piece_diagnoses,
    record_file,
    write_report,
)

#: the records read by default (module notes)
RECORDS = ("105", "130", "197", "209", "234", "148")
WIDTHS_MM = (0.05, 0.08, 0.1, 0.12, 0.14, 0.16, 0.178, 0.2, 0.25, 0.3, 0.356, 0.45, 0.533, 0.711)
FINE = 2000  # points of the log-width grid the curve is read on


def crossings(widths, curve, level) -> list[float]:
    """The widths where ``curve`` (at ascending ``widths``, linear in log width
    between them) equals ``level``; a grid point exactly at the level counts once."""
    lw, d = np.log(np.asarray(widths, float)), np.asarray(curve, float) - level
    out = []
    for i in range(d.size - 1):
        if d[i] == 0.0:
            out.append(float(np.exp(lw[i])))
        elif d[i] * d[i + 1] < 0.0:
            t = d[i] / (d[i] - d[i + 1])
            out.append(float(np.exp(lw[i] + t * (lw[i + 1] - lw[i]))))
    if d[-1] == 0.0:
        out.append(float(np.exp(lw[-1])))
    return out


def consistent(widths, curve, level, tol) -> list[list[float]]:
    """The widths (intervals [lo, hi], read on a fine log grid) whose ``curve`` value
    lies within ``tol`` of ``level``."""
    lw = np.log(np.asarray(widths, float))
    fine = np.linspace(lw[0], lw[-1], FINE)
    inside = np.abs(np.interp(fine, lw, np.asarray(curve, float)) - level) <= tol
    out, start = [], None
    for i, ok in enumerate(inside):
        if ok and start is None:
            start = i
        if start is not None and (not ok or i == inside.size - 1):
            end = i if ok else i - 1
            out.append([float(np.exp(fine[start])), float(np.exp(fine[end]))])
            start = None
    return out


def invert(widths, sim_scores, meas_scores, tol, truth, rng=None, n_boot=1000) -> dict:
    """The inversion of one record (module notes). ``sim_scores``: (seeds, widths);
    ``meas_scores``: one per measured piece; ``truth``: the known width [m]."""
    widths = np.asarray(widths, float)
    sim, meas = np.atleast_2d(np.asarray(sim_scores, float)), np.asarray(meas_scores, float)
    if widths.ndim != 1 or widths.size < 2 or not np.all(np.diff(widths) > 0) or widths[0] <= 0:
        raise ValueError(f"widths must be two or more ascending values > 0, got {widths}")
    if sim.shape[1] != widths.size or meas.size == 0:
        raise ValueError(f"scores: (seeds, {widths.size}) simulated and some measured")
    if not (np.all(np.isfinite(sim)) and np.all(np.isfinite(meas))):
        raise ValueError("a score is not finite: no inversion")
    curve, level = np.median(sim, axis=0), float(np.median(meas))
    cross = crossings(widths, curve, level)
    sets = consistent(widths, curve, level, tol)
    rng = np.random.default_rng(0) if rng is None else rng
    single = []
    for _ in range(n_boot):
        c = np.median(sim[rng.integers(0, sim.shape[0], sim.shape[0])], axis=0)
        m = float(np.median(meas[rng.integers(0, meas.size, meas.size)]))
        x = crossings(widths, c, m)
        if len(x) == 1:
            single.append(x[0])
    estimate = cross[0] if len(cross) == 1 else None
    if estimate is not None:
        why = None
    elif cross:
        why = "the curve is not monotone: several widths give the score"
    else:
        why = f"the measured score lies {'above' if level > curve.max() else 'below'} the curve"
    spread = (
        [round(1e3 * float(np.percentile(single, q)), 4) for q in (16, 50, 84)] if single else None
    )
    return {
        "measured_db": round(level, 2),
        "curve_db": [round(float(c), 2) for c in curve],
        "crossings_mm": [round(1e3 * x, 4) for x in cross],
        "estimate_mm": None if estimate is None else round(1e3 * estimate, 4),
        "estimate_error_pct": None if estimate is None else round(100 * (estimate / truth - 1), 1),
        "why_no_estimate": why,
        "curve_monotone": bool(np.all(np.diff(curve) >= 0)),
        "consistent_mm": [[round(1e3 * a, 4), round(1e3 * b, 4)] for a, b in sets],
        # an interval that ends at the grid's first or last width may go on beyond it
        "consistent_reaches_grid_ends": [
            bool(sets and sets[0][0] <= widths[0] * (1 + 1e-9)),
            bool(sets and sets[-1][1] >= widths[-1] * (1 - 1e-9)),
        ],
        "truth_in_consistent": any(a * (1 - 1e-9) <= truth <= b * (1 + 1e-9) for a, b in sets),
        "bootstrap": {
            "resamples": n_boot,
            "single_crossing_fraction": round(len(single) / n_boot, 3),
            "p16_p50_p84_mm": spread,
        },
    }


def run(rig, data: pathlib.Path, records, widths_mm, seeds, duration, dt, tol) -> dict:
    import jaxgear as jg

    geometry = rig.blocks["de"].geometry  # the fault block's bearing: its defect lines
    out = {}
    for n in records:
        t0 = time.perf_counter()
        path = record_file(data, n)
        rec = jg.load_recording(path, channel="DE")
        kind, size, clock, shaft = known_fault(rec, n)
        pieces = piece_diagnoses(rec, n, duration, geometry, shaft, least=2)
        meas = [d.scores[kind] for d in pieces]
        rigs = [faulted(rig, kind, w * 1e-3, shaft, clock) for w in widths_mm]
        sim = []
        for s in seeds:
            sig = jg.simulate_batch(rigs, seeds=int(s), duration=duration, fs=rec.fs, dt=dt)
            sim.append([jg.diagnose(x, rec.fs, geometry, shaft).scores[kind] for x in sig.accel])
        res = invert(np.asarray(widths_mm) * 1e-3, sim, meas, tol, size)
        out[n] = {
            "record": path.name,
            "fault": kind,
            "clock": clock,
            "edm_width_mm": round(size * 1e3, 4),
            "fs": rec.fs,
            "shaft_hz": shaft,
            "measured_piece_scores_db": [round(float(v), 2) for v in meas],
            "simulated_scores_db": [[round(float(v), 2) for v in row] for row in sim],
            **res,
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        est = res["estimate_mm"]
        print(
            f"record {n} ({kind}, {size * 1e3:.3f} mm): measured {res['measured_db']:.1f} dB; "
            + (
                f"width {est:.3f} mm ({res['estimate_error_pct']:+.0f} %)"
                if est is not None
                else f"no estimate ({res['why_no_estimate']})"
            )  # fmt: skip
            + f"; within {tol:g} dB: {res['consistent_mm']} mm"
            + f" ({'holds' if res['truth_in_consistent'] else 'misses'} the EDM size)",
            file=sys.stderr,
            flush=True,
        )
    return out


def summary(cases: dict) -> dict:
    est = [c for c in cases.values() if c["estimate_mm"] is not None]
    return {
        "records": len(cases),
        "with_an_estimate": len(est),
        "estimate_within_30pct": sum(abs(c["estimate_error_pct"]) <= 30 for c in est),
        "truth_in_consistent": sum(c["truth_in_consistent"] for c in cases.values()),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--rig", default="cwru-fitted", help="cwru-fitted, cwru, or a rig file")
    ap.add_argument("--records", default=",".join(RECORDS),
                    help="CWRU record numbers: drive-end race faults of known size")  # fmt: skip
    ap.add_argument("--widths-mm", default=",".join(map(str, WIDTHS_MM)),
                    help="the slot widths simulated [mm], ascending")  # fmt: skip
    ap.add_argument("--seeds", default="5,6,7", help="slip seeds of the simulations")
    ap.add_argument("--duration", type=float, default=1.0, help="s simulated, and per piece")
    ap.add_argument("--dt", type=float, default=6e-6, help="integration step [s]")
    ap.add_argument(
        "--tol-db",
        type=float,
        default=6.0,
        help="[A] how far the rig's score may be off (the consistent widths)",
    )
    ap.add_argument("--json", default=None, help="write the report here too")
    a = ap.parse_args(argv)
    records = [r.strip() for r in a.records.split(",")]
    if not all(r.isdigit() for r in records):
        ap.error(f"--records takes CWRU record numbers, e.g. 105,130; got {a.records!r}")
    try:
        widths = [float(w) for w in a.widths_mm.split(",")]
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError as e:
        ap.error(f"--widths-mm and --seeds take comma-separated numbers: {e}")
    finite = all(math.isfinite(v) for v in [*widths, a.duration, a.dt, a.tol_db])
    if len(widths) < 2 or not all(w > 0 for w in widths) or widths != sorted(set(widths)):
        ap.error("--widths-mm needs two or more distinct widths > 0, ascending")
    if not (finite and a.duration > 0 and a.dt > 0 and a.tol_db >= 0 and seeds):
        ap.error("--duration and --dt must be finite and > 0, --tol-db >= 0, --seeds given")
    if len(set(records)) != len(records):
        ap.error(f"--records names a record twice: {a.records}")

    import jaxgear as jg

    jg.use_recommended_xla_flags()
    import jax

    jax.config.update("jax_enable_x64", True)
    rig = load_rig(a.rig)
    t0 = time.perf_counter()
    cases = run(rig, pathlib.Path(a.data), records, widths, seeds, a.duration, a.dt, a.tol_db)
    out = {
        "command": "python benchmarks/fault_size_from_lines.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "rig": a.rig,
        "widths_mm": widths,
        "seeds": seeds,
        "duration_s": a.duration,
        "dt": a.dt,
        "tol_db": a.tol_db,
        "summary": summary(cases),
        "records": cases,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    write_report(out, a.json)
    return out


if __name__ == "__main__":
    main()
