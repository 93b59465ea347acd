"""Sim-to-real: a bearing-fault classifier trained on simulated signals only, tested on
every measured CWRU record of a folder (issue 16).

    python benchmarks/sim2real.py --records ../shared/data/cwru [--rig cwru-fitted]
        [--json docs/sim2real.json] [--samples 256] [--piece-s 0.5] [--cache DIR]
        [--classifier auto|forest|boosting|logistic] [--chunk 16] [--dt 6e-6]

1. The training set is the dataset spec ``jaxgear dataset --example cwru-sim2real``
   (``jaxgear/data/cwru_sim2real.toml``) with ``[dataset] rig``, ``n_samples``,
   ``duration`` and ``dt`` taken from the options: domain randomisation over speed
   and load (0-3 hp, 1720-1800 rpm), fault kind (none/outer/inner/ball), size
   (0.007-0.021 in), outer-race position (3, 6, 12 o'clock), slip and noise seeds, the
   transfer path (res_k, res_c, ped_* within a stated spread), preload, excitation,
   sensor noise; the sensor gain is drawn per piece below. The store is cached under
   ``--cache`` by the SHA-256 of the spec text: a second run reuses it.
2. Features, fixed a priori (no measured record is looked at to choose them): on a
   12 kHz signal (48 kHz records are decimated by 4 with an anti-alias FIR, so every
   feature is rate-independent), the squared envelope spectrum (SES) of the fast
   kurtogram's band and of a fixed wide band; the level of each fault family's lines
   (BPFO, BPFI, 2xBSF, 3 harmonics, and BSF, FTF, shaft, the BPFI +-shaft sidebands)
   in dB above the local median, at frequencies scaled by the shaft speed (orders);
   the kurtosis of the kurtogram band; relative band energies. Every feature is
   invariant to the sensor's gain.
3. Classifiers (scikit-learn): a random forest, gradient boosting and a logistic
   regression. ``auto`` (the default) picks the one with the best balanced accuracy
   on a held-out split of the *simulated* set; each one's measured accuracy is
   reported as well (information only: it chose nothing).
4. Test: every CWRU ``.mat`` file in ``--records``; label and faulted bearing from the
   CWRU file name (drive end: SKF 6205 and the DE channel; fan end: SKF 6203 and the
   FE channel; normal: the DE channel), cut into non-overlapping pieces of
   ``--piece-s`` seconds. Prints JSON: per-class accuracy, confusion matrix (rows
   true, columns predicted), overall and balanced accuracy, per-record predictions,
   timings.

The script asserts that the classifier and every choice it made (classifier, feature
set) saw simulated data only: the measured pieces are featurised after the model is
frozen, and their feature matrix never reaches a ``fit``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import pathlib
import pickle
import platform
import re
import sys
import time
import tomllib

import numpy as np
import scipy.signal

CLASSES = ("none", "outer", "inner", "ball")
FS = 12000.0  # feature rate [Hz]: every record and every simulated signal is at (or brought to) it
KIND_CODE = {"N": "none", "OR": "outer", "IR": "inner", "B": "ball"}
#: CWRU nominal speed by motor load [hp] (data README; the Bearing Data Center tables)
CWRU_RPM = {0: 1797.0, 1: 1772.0, 2: 1750.0, 3: 1730.0}
#: the bearing of each end of the CWRU motor (data README), and its accelerometer
END_BEARING = {"de": ("skf6205", "DE"), "fe": ("skf6203", "FE")}
GAIN_RANGE = (0.5, 2.0)  # sensor gain drawn per simulated piece (log-uniform)
LINE_TOL = 0.006  # relative search half-width of a line (speed drift)
HARMONICS = 3

_NAME = re.compile(
    r"^(?:(?P<rate>12|48)k_(?P<end>Drive|Fan)_End_(?P<kind>IR|OR|B)(?P<size>\d{3})"
    r"(?:@(?P<pos>\d{1,2}))?|(?P<normal>normal))_(?P<load>[0-3])_(?P<record>\d+)\.mat$"
)


# ------------------------------------------------------------------ measured records


def parse_cwru_name(name: str) -> dict:
    """Label and faulted bearing of a CWRU file named as the public mirror names them
    (``12k_Drive_End_IR007_0_105.mat``, ``12k_Fan_End_OR007@12_0_302.mat``,
    ``48k_Drive_End_B021_0_226.mat``, ``normal_0_97.mat``).

    Returns a dict: ``label`` (none/outer/inner/ball), ``bearing`` (``de``/``fe``: the
    faulted bearing; ``de`` for a normal record), ``size_in`` (fault diameter [in], 0
    for normal), ``position`` (outer race o'clock, or None), ``load_hp``, ``record``,
    ``fs`` (from the name; None for normal: the loader knows record 97 is 48 kHz).
    Raises ValueError for a name it cannot read.
    """
    m = _NAME.match(pathlib.Path(name).name)
    if not m:
        raise ValueError(f"not a CWRU record name: {name!r}")
    normal = m["normal"] is not None
    return {
        "label": "none" if normal else KIND_CODE[m["kind"]],
        "bearing": "de" if normal or m["end"] == "Drive" else "fe",
        "size_in": 0.0 if normal else int(m["size"]) / 1000.0,
        "position": int(m["pos"]) if m["pos"] else None,
        "load_hp": int(m["load"]),
        "record": int(m["record"]),
        "fs": None if normal else float(m["rate"]) * 1000.0,
    }


def to_feature_rate(x: np.ndarray, fs: float) -> np.ndarray:
    """The signal at `FS`: 48 kHz is decimated by 4 (anti-alias FIR, zero phase)."""
    if fs == FS:
        return np.asarray(x, dtype=float)
    q = fs / FS
    if abs(q - round(q)) > 1e-9 or round(q) < 1:
        raise ValueError(f"a {fs:g} Hz record cannot be brought to {FS:g} Hz by an integer factor")
    return scipy.signal.decimate(np.asarray(x, dtype=float), int(round(q)), ftype="fir")


def pieces(x: np.ndarray, n: int) -> list[np.ndarray]:
    """Non-overlapping pieces of ``n`` samples (the remainder is dropped)."""
    return [x[k * n : (k + 1) * n] for k in range(len(x) // n)]


def measured_pieces(records: pathlib.Path, piece_s: float):
    """Every CWRU .mat file of ``records``: (file name, its parse, [pieces], geometry
    name, nominal shaft speed [Hz]) per record, in file-name order."""
    import jaxgear as jg

    out = []
    for path in sorted(records.glob("*.mat")):
        info = parse_cwru_name(path.name)
        geometry, channel = END_BEARING[info["bearing"]]
        rec = jg.load_recording(path, channel=channel)
        x = to_feature_rate(rec.accel, rec.fs)
        shaft = rec.shaft_hz or CWRU_RPM[info["load_hp"]] / 60.0
        out.append((path.name, info, pieces(x, int(round(piece_s * FS))), geometry, shaft))
    return out


# ------------------------------------------------------------------------- features


def _ses(x: np.ndarray, fs: float, band: tuple[float, float]):
    """Squared envelope spectrum of ``band`` (NumPy; as jaxgear.squared_envelope_spectrum)."""
    n = x.size
    spec = np.fft.fft(x - x.mean())
    f = np.fft.fftfreq(n, 1.0 / fs)
    keep = (f >= band[0]) & (f <= band[1])
    analytic = np.fft.ifft(np.where(keep, 2.0 * spec, 0.0))
    env2 = np.abs(analytic) ** 2
    env2 -= env2.mean()
    return np.fft.rfftfreq(n, 1.0 / fs), np.abs(np.fft.rfft(env2)) / n


def refine_speed(x: np.ndarray, fs: float, nominal: float, rel: float = 0.005) -> float:
    """Shaft speed within +-``rel`` of ``nominal``: the comb of its first 10 harmonics
    with the most spectral power (``nominal`` if none stands out)."""
    power = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size))) ** 2
    freqs = np.arange(power.size) * fs / x.size
    grid = nominal * (1 + np.linspace(-rel, rel, 101))
    score = sum(np.interp(h * grid, freqs, power) for h in range(1, 11))
    best = int(np.argmax(score))
    return float(grid[best]) if score[best] > 2 * np.median(score) else float(nominal)


#: line name -> (fault-frequency key, multiple, offset key or None, offset sign)
LINES = {
    **{f"{h}x{k}": (k, h, None, 0) for k in ("bpfo", "bpfi", "2xbsf") for h in range(1, 4)},
    "bsf": ("bsf", 1, None, 0),
    "ftf": ("ftf", 1, None, 0),
    "shaft": ("shaft", 1, None, 0),
    "2xshaft": ("shaft", 2, None, 0),
    "bpfi-shaft": ("bpfi", 1, "shaft", -1),
    "bpfi+shaft": ("bpfi", 1, "shaft", 1),
    "2xbsf-ftf": ("2xbsf", 1, "ftf", -1),
    "2xbsf+ftf": ("2xbsf", 1, "ftf", 1),
}
FAMILY_KEYS = {"outer": "bpfo", "inner": "bpfi", "ball": "2xbsf"}
ENERGY_EDGES = (0.0, 1500.0, 3000.0, 4500.0, 6000.0)  # Hz: relative band energies
FEATURE_SETS = ("lines", "impulsive", "energy")


def line_levels(f, s, ff: dict) -> dict:
    """Level [dB above the local median] of each line of `LINES` in the SES ``(f, s)``."""
    import jaxgear as jg

    df = f[1] - f[0]
    out = {}
    for name, (key, mult, off, sign) in LINES.items():
        hz = mult * ff[key] + (sign * ff[off] if off else 0.0)
        tol = max(1, int(math.ceil(LINE_TOL * hz / df)))
        out[name] = float(jg.line_db(f, s, hz, tol_bins=tol)[0])
    return out


def features(x, fs: float, geometry, shaft_hz: float) -> dict:
    """The feature vector of one piece (a dict; `FEATURE_SETS` name its groups by prefix).

    ``geometry``: a `jaxgear.BearingGeometry`; ``shaft_hz``: nominal speed, refined from
    the spectrum within +-0.5 %.
    """
    import jaxgear as jg

    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    speed = refine_speed(x, fs, shaft_hz)
    ff = {k: float(v) for k, v in jg.fault_frequencies(geometry, speed).as_dict().items()}
    min_bw = max(600.0, 3 * max(ff["bpfo"], ff["bpfi"], ff["2xbsf"]))
    kg = jg.kurtogram(x, fs, max_level=5, min_bandwidth=min_bw)
    bands = {"kg": (max(kg.band[0], 1.0), kg.band[1]), "wide": (fs / 24, 0.45 * fs)}
    out = {}
    for tag, band in bands.items():
        f, s = _ses(x, fs, band)
        lv = line_levels(f, s, ff)
        for name, db in lv.items():
            out[f"lines.{tag}.{name}"] = db
        for fam, key in FAMILY_KEYS.items():
            vals = [max(lv[f"{h}x{key}"], 0.0) for h in range(1, HARMONICS + 1)]
            out[f"lines.{tag}.score_{fam}"] = float(np.mean(vals))
    for fam in FAMILY_KEYS:
        out[f"lines.max.score_{fam}"] = max(out[f"lines.{t}.score_{fam}"] for t in bands)
    k4 = float(np.mean(x**4) / np.mean(x**2) ** 2)
    out["impulsive.log_kurtosis_band"] = math.log10(max(kg.value, 1e-3) + 1.0)
    out["impulsive.log_kurtosis_raw"] = math.log10(k4)
    out["impulsive.crest"] = float(np.max(np.abs(x)) / np.sqrt(np.mean(x**2)))
    p = np.abs(np.fft.rfft(x)) ** 2
    fr = np.fft.rfftfreq(x.size, 1.0 / fs)
    total = p.sum()
    for lo, hi in zip(ENERGY_EDGES[:-1], ENERGY_EDGES[1:]):
        e = p[(fr >= lo) & (fr < hi)].sum() / total
        out[f"energy.{lo / 1e3:g}-{hi / 1e3:g}kHz_db"] = 10 * math.log10(max(e, 1e-12))
    return out


def feature_matrix(rows: list[dict], names: list[str]) -> np.ndarray:
    return np.array([[r[n] for n in names] for r in rows], dtype=float)


# ------------------------------------------------------------------ simulated training


SPEC_FILE = "cwru_sim2real.toml"


def training_spec(rig: str | None, samples: int | None, duration: float, dt: float | None) -> str:
    """The example spec with ``[dataset]`` rig, n_samples, duration (and dt) replaced."""
    import jaxgear as jg

    text = jg.example_dataset_spec("cwru-sim2real")
    subs = {"rig": f'"{rig}"' if rig else None, "n_samples": samples,
            "duration": duration, "dt": dt}  # fmt: skip
    for key, value in subs.items():
        if value is None:
            continue
        text, n = re.subn(rf"(?m)^{key} = \S+", f"{key} = {value}", text, count=1)
        assert n == 1, key
    tomllib.loads(text)
    return text


def build_training_set(spec: str, cache: pathlib.Path, chunk: int | None, progress: bool):
    """Build the store of ``spec`` under ``cache`` (named by the spec's SHA-256), or
    reuse a complete one. Returns (store path, seconds spent building, reused)."""
    import jaxgear as jg

    digest = hashlib.sha256(spec.encode()).hexdigest()[:16]
    store = cache / f"sim2real_{digest}.zarr"
    cache.mkdir(parents=True, exist_ok=True)
    log = store.with_suffix(".build.json")  # how long the build took, for a reused store
    if store.is_dir():
        try:
            jg.open_dataset(store)  # complete
            built = json.loads(log.read_text()) if log.is_file() else {}
            return store, built.get("seconds"), True
        except Exception:  # incomplete: finish it
            pass
    t = time.perf_counter()
    jg.build_dataset(spec, store, resume=True, chunk=chunk, progress=progress)
    seconds = time.perf_counter() - t
    log.write_text(json.dumps({"seconds": round(seconds, 1), "cpus": os.cpu_count(),
                               "load_avg_1min": round(os.getloadavg()[0], 2)}))  # fmt: skip
    return store, seconds, False


def simulated_features(store: pathlib.Path, piece_s: float, seed: int = 0):
    """Feature rows of every solved sample of ``store``: each stored channel
    (``de.res_y``, ``fe.res_y``) is one view, labelled with the fault of its own
    bearing and analysed with that bearing's geometry; pieces of ``piece_s`` seconds,
    a random sensor gain each. Returns (rows, labels, sample index of each row, view
    (bearing) of each row, number of failed samples)."""
    import jaxgear as jg

    ds = jg.open_dataset(store)
    ok = ds["ok"].values
    speed = ds["shaft_hz"].values
    fs = float(ds.attrs["fs"])
    assert fs == FS, fs
    rng = np.random.default_rng(seed)
    n = int(round(piece_s * fs))
    rows, y, group, view = [], [], [], []
    for c, channel in enumerate(ds["channel"].values):
        block = str(channel).split(".")[0]
        geometry = jg.bearing(END_BEARING[block][0])
        labels = ds["fault_kind_name"].sel(bearing=block).values
        sig = ds["signals"].values[:, c, :]
        for i in np.flatnonzero(ok):
            for p in pieces(np.asarray(sig[i], dtype=float), n):
                gain = math.exp(rng.uniform(*np.log(GAIN_RANGE)))
                rows.append(features(gain * p, fs, geometry, float(speed[i])))
                y.append(str(labels[i]))
                group.append(int(i))
                view.append(block)
    return rows, np.array(y), np.array(group), np.array(view), int(np.sum(~ok))


# ----------------------------------------------------------------------- classifiers


def classifiers(seed: int = 0) -> dict:
    """The candidate classifiers, hyper-parameters fixed a priori (library defaults
    or textbook values; none tuned on any data)."""
    from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return {
        "forest": RandomForestClassifier(
            n_estimators=300, min_samples_leaf=2, class_weight="balanced", random_state=seed
        ),
        "boosting": HistGradientBoostingClassifier(
            max_depth=3,
            learning_rate=0.1,
            max_iter=200,
            class_weight="balanced",
            random_state=seed,
        ),
        "logistic": make_pipeline(
            StandardScaler(), LogisticRegression(C=1.0, max_iter=2000, class_weight="balanced")
        ),
    }


def balanced_accuracy(y, pred) -> float:
    per = [np.mean(pred[y == c] == c) for c in CLASSES if np.any(y == c)]
    return float(np.mean(per))


def report(y, pred) -> dict:
    """Per-class accuracy, confusion matrix (rows true, columns predicted, `CLASSES`
    order), overall and balanced accuracy."""
    y, pred = np.asarray(y), np.asarray(pred)
    cm = [[int(np.sum((y == t) & (pred == p))) for p in CLASSES] for t in CLASSES]
    per = {c: (round(float(np.mean(pred[y == c] == c)), 4) if np.any(y == c) else None)
           for c in CLASSES}  # fmt: skip
    return {
        "accuracy": round(float(np.mean(pred == y)), 4),
        "balanced_accuracy": round(balanced_accuracy(y, pred), 4),
        "n_pieces": int(y.size),
        "per_class": per,
        "per_class_pieces": {c: int(np.sum(y == c)) for c in CLASSES},
        "confusion": {"rows_true_cols_pred": list(CLASSES), "matrix": cm},
    }


def feature_names(rows: list[dict], sets=FEATURE_SETS) -> list[str]:
    return sorted(k for k in rows[0] if k.split(".")[0] in sets)


def train(rows, y, group, *, classifier: str = "auto", sets=FEATURE_SETS, seed: int = 0):
    """Fit on simulated rows only. ``auto``: the candidate with the best balanced
    accuracy on a held-out 25 % of the simulated samples (split by sample, stratified),
    refitted on all of them. Returns (model, names, chosen name, {name: sim val acc})."""
    from sklearn.base import clone
    from sklearn.model_selection import train_test_split

    names = feature_names(rows, sets)
    X = feature_matrix(rows, names)
    cands = classifiers(seed)
    ids = np.unique(group)
    lab = np.array([y[group == g][0] for g in ids])
    val = {}
    if min(np.sum(lab == c) for c in np.unique(lab)) >= 4:  # else too few to hold out
        tr, va = train_test_split(ids, test_size=0.25, stratify=lab, random_state=seed)
        itr, iva = np.isin(group, tr), np.isin(group, va)
        for name, model in cands.items():
            if classifier not in ("auto", name):
                continue
            m = clone(model).fit(X[itr], y[itr])
            val[name] = round(balanced_accuracy(y[iva], m.predict(X[iva])), 4)
    if classifier == "auto":
        assert val, "auto needs at least 4 simulated signals of each class"
    chosen = max(val, key=val.get) if classifier == "auto" else classifier
    return clone(cands[chosen]).fit(X, y), names, chosen, val


# ------------------------------------------------------------------------------ main


def measured_features(measured) -> list[list[dict]]:
    """Feature rows of every piece of every measured record (`measured_pieces`)."""
    import jaxgear as jg

    return [
        [features(p, FS, jg.bearing(geo), shaft) for p in ps] for _, _, ps, geo, shaft in measured
    ]


def evaluate(model, names, measured, rows) -> tuple[dict, list]:
    """Predict every measured piece with the frozen ``model`` (``rows``: their
    `measured_features`): the report and the per-record rows."""
    y, pred, per_record = [], [], []
    for (fname, info, ps, geo, _), r in zip(measured, rows):
        p = model.predict(feature_matrix(r, names))
        y += [info["label"]] * len(ps)
        pred += list(p)
        counts = {c: int(np.sum(p == c)) for c in CLASSES}
        per_record.append({"file": fname, "label": info["label"], "bearing": info["bearing"],
                           "geometry": geo, "size_in": info["size_in"],
                           "position": info["position"], "pieces": len(ps),
                           "predicted": counts,
                           "accuracy": round(counts[info["label"]] / len(ps), 4)})  # fmt: skip
    return report(y, np.array(pred)), per_record


#: record subsets reported apart: the 7 records of notebook 04 / issue 16's baseline
#: (0.61 there), and the drive-end 12 kHz faults with the normal record
SUBSETS = {
    "issue16_7_records": (97, 105, 209, 130, 234, 118, 222),
    "drive_end_12k_and_normal": None,
}


def subsets(per_record: list) -> dict:
    """Accuracy over `SUBSETS` of the records (those present)."""
    out = {}
    for name, numbers in SUBSETS.items():
        if numbers is None:
            keep = [r for r in per_record if r["file"].startswith(("12k_Drive", "normal"))]
        else:
            keep = [r for r in per_record if parse_cwru_name(r["file"])["record"] in numbers]
        n = sum(r["pieces"] for r in keep)
        if n:
            hit = sum(r["predicted"][r["label"]] for r in keep)
            out[name] = {"records": len(keep), "pieces": n, "accuracy": round(hit / n, 4)}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", required=True, type=pathlib.Path, help="folder of CWRU .mat files")
    ap.add_argument("--rig", default="cwru-fitted", choices=("cwru", "cwru-fitted"))
    ap.add_argument("--json", type=pathlib.Path, help="write the JSON report here too")
    ap.add_argument("--samples", type=int, default=None, help="simulated signals (spec: 256)")
    ap.add_argument("--piece-s", type=float, default=0.5, help="piece length [s]")
    ap.add_argument("--sim-duration", type=float, default=None,
                    help="seconds per simulated signal (default: one piece)")  # fmt: skip
    ap.add_argument("--dt", type=float, default=None, help="integration step [s] (spec: 6e-6)")
    ap.add_argument("--chunk", type=int, default=None, help="samples per chunk (spec: 16)")
    cache = pathlib.Path(os.environ.get("JAXGEAR_CACHE", "~/.cache/jaxgear")).expanduser()
    ap.add_argument("--cache", type=pathlib.Path, default=cache,
                    help="where the training store is kept, by spec hash")  # fmt: skip
    ap.add_argument(
        "--classifier", default="auto", choices=("auto", "forest", "boosting", "logistic")
    )
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)

    import jax

    import jaxgear as jg

    jg.use_recommended_xla_flags()
    jax.config.update("jax_enable_x64", True)
    t0 = time.perf_counter()
    spec = training_spec(a.rig, a.samples, a.sim_duration or a.piece_s, a.dt)
    store, build_s, reused = build_training_set(spec, a.cache, a.chunk, not a.no_progress)
    t1 = time.perf_counter()
    rows, y, group, _, failed = simulated_features(store, a.piece_s)
    model, names, chosen, val = train(rows, y, group, classifier=a.classifier)
    t2 = time.perf_counter()

    # The model and every choice (classifier, features) are frozen here; only now are
    # the measured records read. Nothing below calls fit on measured data: the model's
    # bytes are the same after the test, and no measured piece's feature vector is in
    # the training matrix.
    frozen = (chosen, tuple(names), dict(val), hashlib.sha256(pickle.dumps(model)).hexdigest())
    measured = measured_pieces(a.records, a.piece_s)
    if not measured:
        raise SystemExit(f"no CWRU .mat records in {a.records}")
    mrows = measured_features(measured)
    result, per_record = evaluate(model, names, measured, mrows)
    train_rows = {r.tobytes() for r in feature_matrix(rows, names)}
    for (fname, *_), r in zip(measured, mrows):
        assert not {x.tobytes() for x in feature_matrix(r, names)} & train_rows, fname
    others = {}
    if a.classifier == "auto":  # information only: each candidate's measured accuracy
        for name in val:
            if name != chosen:
                m, _, _, _ = train(rows, y, group, classifier=name)
                others[name] = evaluate(m, names, measured, mrows)[0]
    assert frozen == (
        chosen,
        tuple(names),
        dict(val),
        hashlib.sha256(pickle.dumps(model)).hexdigest(),
    )
    t3 = time.perf_counter()
    out = {
        "command": "python benchmarks/sim2real.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "rig": a.rig,
        "training": {
            "spec": "jaxgear dataset --example cwru-sim2real (n_samples, duration, dt, rig "
            "replaced by the options)",
            "spec_sha256": hashlib.sha256(spec.encode()).hexdigest(),
            "store": str(store),
            "n_signals": int(tomllib.loads(spec)["dataset"]["n_samples"]),
            "failed_signals": failed,
            "n_pieces": int(len(y)),
            "generation_s": None if build_s is None else round(build_s, 1),  # also reused
            "reused_store": reused,
            "measured_records_used": 0,
        },
        "classifier": chosen,
        "sim_validation_balanced_accuracy": val,
        "n_features": len(names),
        "piece_s": a.piece_s,
        "feature_rate_hz": FS,
        "test": result,
        "subsets": subsets(per_record),
        "records": per_record,
        "other_classifiers_on_measured": {
            k: {
                "accuracy": v["accuracy"],
                "balanced_accuracy": v["balanced_accuracy"],
                "per_class": v["per_class"],
            }
            for k, v in others.items()
        },  # fmt: skip
        "timing_s": {
            "dataset": round(t1 - t0, 1),
            "features_and_training": round(t2 - t1, 1),
            "test": round(t3 - t2, 1),
        },  # fmt: skip
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_avg_1min": round(os.getloadavg()[0], 2),
        },  # fmt: skip
        "jaxgear_version": jg.__version__,
    }
    text = json.dumps(out, indent=1)
    print(text)
    if a.json:
        a.json.write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
