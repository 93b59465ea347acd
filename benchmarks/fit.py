"""Full-size identification runs: synthetic recovery and the fit to a real CWRU record.

    python benchmarks/fit.py synthetic --rig cwru [--method lm] [--params P,...]
        [--truth-modes F:ZETA:GAIN,... [--mode-freq-spread 0.05]]
    python benchmarks/fit.py real [--out-dir docs]

``synthetic``: the "measured" signal is simulated from the rig's own parameters (with
the broadband excitation on) with other slip and noise seeds; the fit starts from
every trained parameter multiplied by a random factor in [0.5, 2] and reports, per
parameter, the fitted / true ratio, the reported std and the identifiability status.

``real``: fits the CWRU rig to the healthy 48 kHz record normal_0_97 (DE), then
simulates 0.007 in inner and outer faults at the records' speed with the fitted
parameters, at 12 kHz, and diagnoses them beside the measured 12 kHz records 105
(inner) and 130 (outer): verdicts and kurtogram bands. Prints JSON.

``default``: issue 14's first target. The "measured" record (``--measured-s``, 1 s at
48 kHz by default) is simulated from the CWRU rig with every parameter of
``jaxgear params --rig cwru --fittable`` and the excitation level multiplied by a
random factor in [0.7, 1.4] (no measurement noise: the CLI's default model has
none); then ``jaxgear fit meas.npz --rig cwru --seed 3 --out ... --report ...`` runs
with all its defaults (in this process) and the report is compared with the truth.
``--fit-seed 3,4,5`` runs it once per fit seed and summarises (`default_seeds`);
``--record-seed 7,8,9`` once per "measured" record (its slip seed).

``methods``: the same kind of synthetic problem, smaller (``--params``, default the
DE block and the level; ``--duration`` per seed), fitted by each of
``--methods`` twice from the same start: the first run includes compilation, the
second is the optimisation alone. Iterations, evaluations, wall times, final loss,
converged flag and the error against the truth.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

import jaxgear as jg

jg.use_recommended_xla_flags()  # before any JAX computation: ~10x faster on CPU

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

import identification as idf  # noqa: E402

DATA = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _truth_modes(rig, text):
    """``rig`` with the sensor modes ``F:ZETA:GAIN,...`` on its sensor's block."""
    block = rig.sensor.split(".")[0]
    modes = {}
    for k, item in enumerate(text.split(",")):
        f, z, g = (float(v) for v in item.split(":"))
        modes[f"m{k + 1}"] = jg.SensorMode(freq_hz=f, zeta=z, gain=g)
    return jg.with_modes(rig, block, modes)


def synthetic(a):
    fs = 48000.0 if a.rig == "cwru" else 50000.0
    rig = idf.with_excitation(jg.rig(a.rig), 20000.0, a.force_psd)
    if a.truth_modes:
        rig = _truth_modes(rig, a.truth_modes)
    paths = a.params.split(",") if a.params else list(idf.fittable_paths(rig))
    t0 = time.perf_counter()
    sig = jg.simulate(
        rig, duration=a.measured_s, fs=fs, dt=a.dt, seed=1001, noise_std=a.noise, noise_seed=9
    )
    target = idf.make_target(
        sig.accel, fs, band=(500.0, 20000.0), nperseg=a.nperseg, noise_std=a.noise
    )
    space = idf.param_space(rig, paths)
    rng = np.random.default_rng(a.seed)
    true = np.array([float(np.asarray(jg.get_path(rig, p))) for p in paths])
    start = true * np.exp(rng.uniform(np.log(0.5), np.log(2.0), len(paths)))
    # a mode's frequency starts where peak picking puts it (`add_modes`), within
    # --mode-freq-spread of the truth, not anywhere in [0.5, 2]
    u = rng.uniform(-1.0, 1.0, len(paths))
    for i, p in enumerate(paths):
        if p.endswith(".freq_hz"):
            start[i] = true[i] * (1.0 + a.mode_freq_spread * u[i])
    res = idf.fit(
        rig,
        target,
        space=space,
        start=start,
        method=a.method,
        steps=a.steps,
        duration=a.duration,
        seeds=a.seeds,
        learning_rate=a.lr,
        dt=a.dt,
        progress=True,
    )
    rows = {}
    reported = res.report()["params"]
    for i, p in enumerate(paths):
        rows[p] = {
            "kind": reported[p]["kind"],
            "start_ratio": round(float(start[i] / true[i]), 4),
            "fitted_ratio": round(float(res.fitted[i] / true[i]), 5),
            "rel_std": float(res.rel_std[i]),
            "status": res.status[i],
        }
    tol = {"stiffness": 0.03, "damping": 0.10, "other": 0.10}
    ok = all(
        abs(r["fitted_ratio"] - 1) < tol[r["kind"]]
        for r in rows.values()
        if r["status"] == "identified"
    )
    return {
        "case": f"synthetic recovery, rig {a.rig}",
        "command": " ".join(sys.argv),
        "n_params": len(paths),
        "settings": {
            "truth_modes": a.truth_modes,
            "mode_freq_spread": a.mode_freq_spread if a.truth_modes else None,
            "method": a.method,
            "steps": a.steps,
            "duration_s": a.duration,
            "seeds": a.seeds,
            "measured_s": a.measured_s,
            "nperseg": a.nperseg,
            "noise_std": a.noise,
            "band_hz": [500.0, 20000.0],
        },
        "initial_loss": res.initial_loss,
        "final_loss": res.final_loss,
        "steps": res.steps,
        "message": res.message,
        "wall_s": round(time.perf_counter() - t0, 1),
        "identified_within_tolerance": ok,
        "params": rows,
    }


def _truth(rig, paths, seed):
    rng = np.random.default_rng(seed)
    factors = np.exp(rng.uniform(np.log(0.7), np.log(1.4), len(paths)))
    true = np.array([float(np.asarray(jg.get_path(rig, p))) for p in paths]) * factors
    for p, v in zip(paths, true):
        rig = jg.set_path(rig, p, float(v))
    return rig, true, factors


def default(a):
    """`jaxgear fit` with all defaults on a synthetic CWRU record (issue 14, target 1)."""
    import tempfile

    from jaxgear.cli import main as cli

    fs = 48000.0
    base = jg.rig("cwru")
    paths = list(idf.fittable_paths(base))
    exc = idf.with_excitation(base, 0.45 * fs, a.force_psd)
    true_rig, true, factors = _truth(exc, paths + ["operating.force_psd"], a.seed)
    t0 = time.perf_counter()
    sig = jg.simulate(true_rig, duration=a.measured_s, fs=fs, seed=a.record_seed)
    sim_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        meas = pathlib.Path(tmp) / "meas.npz"
        np.savez(meas, accel=sig.accel, fs=np.float64(fs))
        rep_path = pathlib.Path(tmp) / "rep.json"
        argv = ["fit", str(meas), "--rig", "cwru", "--seed", str(a.fit_seed), "--quiet"]
        if a.start_at_truth:  # the fit starts at the truth: where is its objective's optimum?
            truth_file = pathlib.Path(tmp) / "truth.toml"
            truth_file.write_text(jg.to_toml(true_rig))
            argv += ["--config", str(truth_file)]
        argv += ["--out", str(pathlib.Path(tmp) / "fitted.toml"), "--report", str(rep_path)]
        argv += a.cli_args.split() if a.cli_args else []
        t0 = time.perf_counter()
        rc = cli(argv)
        fit_s = time.perf_counter() - t0
        rep = json.loads(rep_path.read_text()) if rep_path.exists() else {}
    tol = {"stiffness": 0.03, "damping": 0.10, "other": 0.10}
    rows, ok = {}, True
    for p, t in zip(paths + ["operating.force_psd"], true):
        r = rep.get("params", {}).get(p)
        if r is None:
            continue
        err = r["fitted"] / t - 1
        row = {
            "kind": r["kind"],
            "start_over_truth": round(float(r["initial"] / t), 4),
            "fitted_over_truth": round(float(r["fitted"] / t), 5),
            "rel_error": float(err),
            "rel_std": r["rel_std"],
            "error_in_std": float(abs(np.log(r["fitted"] / t)) / r["rel_std"])
            if r["rel_std"]
            else None,
            "status": r["status"],
            "status_reason": r.get("status_reason", ""),
        }
        if r["status"] == "identified":
            row["within_2_std"] = bool(row["error_in_std"] <= 2)
            row["within_tolerance"] = bool(abs(err) < tol[r["kind"]])
            ok = ok and row["within_2_std"] and row["within_tolerance"]
        rows[p] = row
    ident = {p for p, r in rows.items() if r["status"] == "identified"}
    # a fit that failed, or identified nothing (e.g. did not converge), meets no target
    ok = ok and rc == 0 and bool(ident)
    need = {"blocks.de.res_k", "blocks.de.res_c", "blocks.de.ped_ky"}
    return {
        "case": "issue 14 target 1: jaxgear fit with all defaults, synthetic CWRU record",
        "command": " ".join(sys.argv),
        "cli": "jaxgear "
        + " ".join(a if not a.startswith("/") else pathlib.Path(a).name for a in argv),
        "settings": {
            "measured_s": a.measured_s,
            "truth_seed": a.seed,
            "record_seed": a.record_seed,
            "start": "truth" if a.start_at_truth else "nominal",
            "fit_seed": a.fit_seed,
            "factors": [round(float(f), 4) for f in factors],
            "force_psd_nominal": a.force_psd,
            "measurement_noise": 0.0,
        },
        "exit_code": rc,
        "stderr_note": "the CLI's persistent compilation cache may hold programs of an "
        "earlier run of this case",
        "measured_simulation_s": round(sim_s, 1),
        "fit_wall_s": round(fit_s, 1),
        "method": rep.get("method"),
        "converged": rep.get("converged"),
        "reason": rep.get("reason"),
        "steps": rep.get("steps"),
        "evaluations": rep.get("evaluations"),
        "initial_loss": rep.get("initial_loss"),
        "final_loss": rep.get("final_loss"),
        "targets": {
            "converged_within_5_min": bool(rep.get("converged")) and bool(fit_s <= 300),
            "identified_within_2_std_and_tolerance": ok,
            "de_res_k_res_c_ped_ky_identified": bool(need <= ident),
        },
        "params": rows,
    }


def default_seeds(a, seeds, vary="fit"):
    """``default`` once per fit seed (the same record, start and truth), or with
    ``vary="record"`` once per slip seed of the "measured" record (the same truth, start
    and fit seed: independent records): how often one run meets the target. With k
    identified parameters whose reported std is right, all k fall within 2 std with
    probability 0.954^k (0.79 for k = 5), so one run can miss by chance; the z-scores
    (error / reported std) of every identified parameter over the runs tell a
    miscalibrated std (rms z >> 1) from an unlucky run."""
    import copy

    if len(set(seeds)) != len(seeds):
        option = "--record-seed" if vary == "record" else "--fit-seed"
        raise SystemExit(f"{option} lists a seed twice: {seeds}")
    runs = {}
    for s in seeds:
        b = copy.copy(a)
        if vary == "record":
            b.record_seed = s
        else:
            b.fit_seed = s
        runs[str(s)] = default(b)
    z = [r["error_in_std"] for run in runs.values() for r in run["params"].values()
         if r["status"] == "identified"]  # fmt: skip
    met = [run["targets"]["identified_within_2_std_and_tolerance"] for run in runs.values()]
    return {
        "case": "issue 14 target 1 (jaxgear fit, all defaults, synthetic CWRU record) per "
        + ("record seed" if vary == "record" else "fit seed"),
        "command": " ".join(sys.argv),
        ("record_seeds" if vary == "record" else "fit_seeds"): seeds,
        "summary": {
            "runs": len(runs),
            "all_targets_met": sum(all(run["targets"].values()) for run in runs.values()),
            "identified_within_2_std_and_tolerance": sum(met),
            "converged": sum(bool(run["converged"]) for run in runs.values()),
            "fit_wall_s_median": float(np.median([run["fit_wall_s"] for run in runs.values()])),
            "identified_z": {"n": len(z), "rms": float(np.sqrt(np.mean(np.square(z)))),
                             "max": float(np.max(z)), "over_2": int(np.sum(np.asarray(z) > 2))}
            if z else {"n": 0},
        },  # fmt: skip
        "runs": runs,
    }


def methods(a):
    """Each method twice on one synthetic CWRU problem (cold: with compilation; warm)."""
    fs = 48000.0
    exc = idf.with_excitation(jg.rig("cwru"), 20000.0, a.force_psd)
    paths = (
        a.params.split(",")
        if a.params
        else [
            "blocks.de.ped_ky",
            "blocks.de.ped_cy",
            "blocks.de.res_k",
            "blocks.de.res_c",
            "blocks.de.bear_c",
            "operating.force_psd",
        ]
    )
    true_rig, true, factors = _truth(exc, paths, a.seed)
    sig = jg.simulate(true_rig, duration=a.measured_s, fs=fs, dt=a.dt, seed=1001)
    target = idf.make_target(sig.accel, fs, band=(500.0, 20000.0), nperseg=a.nperseg)
    space = idf.param_space(exc, paths)  # starts from the nominal values
    out = []
    for m in a.methods.split(","):
        runs = []
        for _ in range(2):
            t0 = time.perf_counter()
            res = idf.fit(
                exc,
                target,
                space=space,
                method=m,
                steps=a.steps,
                duration=a.duration,
                seeds=a.seeds,
                dt=a.dt,
                resample=False if m == "adam" else None,
                progress=False,
            )
            runs.append(time.perf_counter() - t0)
        err = res.fitted / true - 1
        out.append(
            {
                "method": m,
                "converged": res.converged,
                "reason": res.reason,
                "iterations": res.steps,
                "evaluations": res.evaluations,
                "wall_s_with_compile": round(runs[0], 1),
                "wall_s": round(runs[1], 1),
                "initial_loss": res.initial_loss,
                "final_loss": res.final_loss,
                "max_rel_error_identified": max(
                    [abs(float(e)) for e, s in zip(err, res.status) if s == "identified"],
                    default=None,
                ),
                "rel_error": {p: round(float(e), 5) for p, e in zip(paths, err)},
                "status": dict(zip(paths, res.status)),
            }
        )
        print(json.dumps(out[-1]), file=sys.stderr)
    return {
        "case": "method comparison, synthetic CWRU (truth = nominal x factors in [0.7, 1.4])",
        "command": " ".join(sys.argv),
        "settings": {
            "params": paths,
            "factors": [round(float(f), 4) for f in factors],
            "steps": a.steps,
            "duration_s": a.duration,
            "seeds": a.seeds,
            "measured_s": a.measured_s,
            "nperseg": a.nperseg,
            "dt": a.dt,
            "machine": f"{os.cpu_count()} CPU cores (shared), load {os.getloadavg()[0]:.1f}",
        },
        "runs": out,
    }


def real(a):
    out = pathlib.Path(a.out_dir)
    rec = jg.load_recording(DATA / "cwru" / "normal_0_97.mat", channel="DE")
    x = rec.accel
    band = (500.0, 20000.0)
    rig = jg.set_path(jg.rig("cwru"), "operating.shaft_hz", float(rec.shaft_hz))
    target = idf.make_target(x, rec.fs, band=band, nperseg=a.nperseg)
    rig = idf.calibrate_excitation(
        idf.with_excitation(rig, 0.45 * rec.fs), target, duration=a.duration
    )
    space = idf.param_space(rig, a.params.split(",") if a.params else None)
    t0 = time.perf_counter()
    res = idf.fit(
        rig,
        target,
        space=space,
        method=a.method,
        steps=a.steps,
        duration=a.duration,
        seeds=a.seeds,
        learning_rate=a.lr,
        progress=True,
    )
    fit_s = time.perf_counter() - t0
    (out / "fit_cwru_normal.toml").write_text(jg.to_toml(res.rig))

    # PSD distance before / after on independent seeds, and the figure
    plan, dt = jg.make_plan(0.5, rec.fs, channels=(rig.sensor,))
    run = eqx.filter_jit(jg.trajectory)
    keys = jax.random.split(jax.random.key(777), 4)
    sims = [
        np.stack([np.asarray(run(r, k, dt, plan)[0][:, 0]) for k in keys]) for r in (rig, res.rig)
    ]
    d0 = idf.log_psd_distance(sims[0], x, rec.fs, band, a.nperseg)
    d1 = idf.log_psd_distance(sims[1], x, rec.fs, band, a.nperseg)
    idf.plot_fit(
        x,
        rec.fs,
        sims[0],
        sims[1],
        res.history,
        out / "fit_cwru_normal.png",
        band=band,
        nperseg=a.nperseg,
        title="CWRU rig fitted to normal_0_97 (DE, 48 kHz)",
    )

    # predictions at 12 kHz vs the measured fault records
    preds = {}
    geometry = res.rig.blocks["de"].geometry
    for kind, record in (
        ("inner", "12k_Drive_End_IR007_0_105.mat"),
        ("outer", "12k_Drive_End_OR007@6_0_130.mat"),
    ):
        meas = jg.load_recording(DATA / "cwru" / record, channel="DE")
        r = jg.set_path(res.rig, "operating.shaft_hz", float(meas.shaft_hz))
        angle = jg.load_zone_angle(r, "de") if kind == "outer" else None
        r = jg.with_fault(r, "de", jg.fault(kind, jg.DEFAULT_FAULT_WIDTH[kind], angle=angle))
        sim = jg.simulate(r, duration=a.predict_s, fs=meas.fs, seed=5)
        dm = jg.diagnose(meas.accel, meas.fs, geometry, float(meas.shaft_hz))
        ds = jg.diagnose(sim.accel, sim.fs, geometry, float(meas.shaft_hz))
        lo, hi = max(dm.band_hz[0], ds.band_hz[0]), min(dm.band_hz[1], ds.band_hz[1])
        preds[kind] = {
            "record": record,
            "measured": {"verdict": dm.verdict, "band_hz": dm.band_hz, "scores": dm.scores},
            "simulated": {"verdict": ds.verdict, "band_hz": ds.band_hz, "scores": ds.scores},
            "same_verdict": dm.verdict == ds.verdict,
            "band_overlap_hz": max(0.0, hi - lo),
            "psd_distance_db2_0.5_to_5.4khz": idf.log_psd_distance(
                sim.accel, meas.accel, meas.fs, (500.0, 5400.0), 512
            ),
        }
    return {
        "case": "CWRU rig fitted to normal_0_97.mat DE (48 kHz), predictions of 105 and 130",
        "command": " ".join(sys.argv),
        "settings": {
            "method": a.method,
            "steps": a.steps,
            "duration_s": a.duration,
            "seeds": a.seeds,
            "nperseg": a.nperseg,
            "band_hz": list(band),
        },
        "fit_wall_s": round(fit_s, 1),
        "message": res.message,
        "loss_fit_seeds": {"initial": res.initial_loss, "final": res.final_loss},
        "log_psd_distance_db2_independent_seeds": {"before": d0, "after": d1},
        "rms_db": {"before": d0**0.5, "after": d1**0.5},
        "params": res.report()["params"],
        "predictions": preds,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case", choices=["synthetic", "real", "default", "methods"])
    ap.add_argument("--methods", default="lm,optx-gn,optx-lm,lbfgs")
    ap.add_argument("--cli-args", help="default: extra jaxgear fit options")
    ap.add_argument("--rig", default="cwru")
    ap.add_argument("--method", default="lm")
    ap.add_argument("--params")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--nperseg", type=int, default=512)
    ap.add_argument("--measured-s", type=float, default=None, help="(2; default: 1)")
    ap.add_argument("--noise", type=float, default=1e-3)
    ap.add_argument("--force-psd", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=None, help="of the start/truth (5; default: 7)")
    ap.add_argument(
        "--fit-seed",
        default="3",
        help="default: jaxgear fit's --seed (the issue's: 3); a list (3,4,5) runs each",
    )
    ap.add_argument(
        "--truth-modes",
        help="synthetic: sensor modes F:ZETA:GAIN,... on the truth rig's sensor block (fitted)",
    )
    ap.add_argument(
        "--mode-freq-spread",
        type=float,
        default=0.05,
        help="synthetic: a mode frequency starts within this fraction of the truth",
    )
    ap.add_argument(
        "--record-seed",
        default="7",
        help="default: slip seed of the measured record (7); a list (7,8,9) runs one fit "
        "per record (with the first --fit-seed)",
    )
    ap.add_argument(
        "--start-at-truth",
        action="store_true",
        help="default: start the fit at the truth (--config): tells an optimiser that stops "
        "short from an objective whose optimum is elsewhere",
    )
    ap.add_argument("--predict-s", type=float, default=2.0)
    ap.add_argument("--out-dir", default="docs")
    ap.add_argument("--dt", type=float, default=jg.DEFAULT_DT, help="integration step [s]")
    ap.add_argument("--json", help="also write the JSON here")
    a = ap.parse_args()
    if a.case == "default" and a.measured_s is None:
        a.measured_s = 1.0
    a.measured_s = 2.0 if a.measured_s is None else a.measured_s
    a.seed = (7 if a.case == "default" else 5) if a.seed is None else a.seed
    cases = {"synthetic": synthetic, "real": real, "default": default, "methods": methods}
    seeds = [int(v) for v in a.fit_seed.split(",")]
    records = [int(v) for v in a.record_seed.split(",")]
    if a.case == "default" and len(seeds) > 1 and len(records) > 1:
        raise SystemExit("--fit-seed and --record-seed: vary one of them")
    a.record_seed = records[0]
    if a.case == "default" and len(seeds) > 1:
        result = default_seeds(a, seeds)
    elif a.case == "default" and len(records) > 1:
        a.fit_seed = seeds[0]
        result = default_seeds(a, records, vary="record")
    else:
        a.fit_seed = seeds[0]
        result = cases[a.case](a)
    text = json.dumps(result, indent=1)
    print(text)
    if a.json:
        pathlib.Path(a.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
