"""Sim-to-real: a bearing-fault classifier trained on simulated signals only, tested on
every measured CWRU record of a folder (issue 16).

    python benchmarks/sim2real.py --records ../shared/data/cwru [--rig cwru-fitted]
        [--json docs/sim2real.json] [--samples 512] [--piece-s 0.5] [--cache DIR]
        [--classifier auto|forest|boosting|logistic] [--features auto|all|invariant]
        [--ablation] [--cnn] [--chunk 16] [--dt 6e-6]

1. The training set is the dataset spec ``jaxgear dataset --example cwru-sim2real``
   (``jaxgear/data/cwru_sim2real.toml``) with ``[dataset] rig``, ``n_samples``,
   ``duration`` and ``dt`` taken from the options: domain randomisation over speed
   and load (0-3 hp, 1720-1800 rpm; a horizontal load too), fault kind, size
   (0.007-0.021 in; a ball fault's depth from its own range, weak ones included),
   outer-race position (3, 6, 12 o'clock), slip and noise seeds, the transfer path
   (res_k, res_c, ped_* within a stated spread), preload, excitation (x/÷ 10), sensor
   noise; the sensor gain and a shaft-rate (1x, 2x) amplitude modulation, the
   unbalance and misalignment the simulated rotor lacks, are drawn per piece when it
   is featurised (`shaft_modulation`). The store is cached under
   ``--cache`` by the SHA-256 of the canonical spec (its values, not its comments): a
   second run reuses it.
2. Features, fixed a priori (no measured record is looked at to choose them): on a
   12 kHz signal (48 kHz records are decimated by 4 with an anti-alias FIR, so every
   feature is rate-independent), the squared envelope spectrum (SES) of the fast
   kurtogram's band and of a fixed wide band; the level of each fault family's lines
   (BPFO, BPFI, 2xBSF, 3 harmonics, and BSF, FTF, shaft, the BPFI +-shaft sidebands)
   in dB above the local median, at frequencies scaled by the shaft speed (orders);
   the kurtosis of the kurtogram band; relative band energies; each family's score
   above the best other family's. Every feature is invariant to the sensor's gain.
   Two candidate sets (`CANDIDATE_SETS`): ``all`` and ``invariant`` (no band
   energies, no absolute shaft lines, with the family contrasts).
3. Classifiers (scikit-learn): a random forest, gradient boosting and a logistic
   regression. ``auto`` (the default) picks the (feature set, classifier) pair with
   the best balanced accuracy on two *shifted* folds of the *simulated* set (train on
   the signals whose resonance stiffness is below its median, validate above, and
   back: an unseen transfer path); each other pair's measured accuracy is reported as
   well (information only: it chose nothing), and so is the chosen design's with
   other classifier seeds (`seed_spread_on_measured`: the forest's own randomness).
   The report also holds the domain gap (`domain_gap`: per feature and class,
   simulated vs measured), what each measured record's envelope shows whatever the
   classifier (`envelope_reading`: the strongest fault family per piece), with
   ``--ablation`` which randomisation matters (`ablation`), and with ``--cnn`` a small
   1-D CNN (equinox, optax) on the SES around the fault lines (`family_windows`),
   scored on the same shifted simulated folds (`cnn`: reported beside the chosen
   design, never substituted for it; ``better_than_chosen_on_sim_validation`` says
   whether it would win there, which on the shipped set it does not).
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
#: CWRU nominal speed by motor load [hp] (data README; the Bearing Data Center tables)
#: the bearing of each end of the CWRU motor (data README), and its accelerometer
END_BEARING = {"de": ("skf6205", "DE"), "fe": ("skf6203", "FE")}
GAIN_RANGE = (0.5, 2.0)  # sensor gain drawn per simulated piece (log-uniform)
#: depth of the shaft-rate (1x, 2x) amplitude modulation drawn per simulated piece
#: (log-uniform, each harmonic its own depth and phase; 0 turns it off). The simulated
#: rotor is perfectly balanced and aligned, a real one is not: unbalance (1x) and
#: misalignment (2x) modulate the bearing load and the transmitted vibration, so the
#: measured envelope spectra carry shaft lines in every class (healthy 97: 6-11 dB,
#: outer 130/234: 15-20 dB above the median), the simulated ones only for an inner-race
#: fault. Depth m gives a line of about m^2 B T above the SES median (B the band,
#: T the piece length): 0.01-0.4 spans 0-20 dB in a 1.5 kHz band.
SHAFT_AM_RANGE = (0.01, 0.4)
LINE_TOL = 0.006  # relative search half-width of a line (speed drift)
HARMONICS = 3


# ------------------------------------------------------------------ measured records


def parse_cwru_name(name: str) -> dict:
    """Label and faulted bearing of a CWRU file named as the public mirror names them
    (``12k_Drive_End_IR007_0_105.mat``, ``12k_Fan_End_OR007@12_0_302.mat``,
    ``48k_Drive_End_B021_0_226.mat``, ``normal_0_97.mat``: read from the name,
    `jaxgear.diagnostics.cwru_record_from_name`), or as CWRU's own downloads name them
    (``105.mat``: `jaxgear.diagnostics.CWRU_RECORDS` labels the record).

    Returns a dict: ``label`` (none/outer/inner/ball), ``bearing`` (``de``/``fe``: the
    faulted bearing; ``de`` for a normal record), ``size_in`` (fault diameter [in], 0
    for normal), ``position`` (outer race o'clock, or None), ``load_hp``, ``record``,
    ``fs``. Raises ValueError for a name it cannot read.
    """
    import jaxgear as jg

    info = jg.diagnostics.cwru_label(pathlib.Path(name).name)
    if info is None:
        raise ValueError(f"not a CWRU record name: {name!r}")
    return catalogue_info(info)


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


def catalogue_info(info) -> dict:
    """`parse_cwru_name`'s dict for a `jaxgear.diagnostics.CWRURecord`."""
    return {"label": info.fault, "bearing": info.end.lower(), "size_in": info.size_in,
            "position": info.position, "load_hp": info.load_hp, "record": info.record,
            "fs": info.fs}  # fmt: skip


def measured_pieces(records: pathlib.Path, piece_s: float):
    """Every CWRU .mat file of ``records``: (file name, its parse, [pieces], geometry
    name, nominal shaft speed [Hz]) per record, in file-name order."""
    import jaxgear as jg

    out = []
    for path in sorted(p for p in records.iterdir() if p.suffix.lower() == ".mat"):
        try:
            info = parse_cwru_name(path.name)
        except ValueError:  # no record in the name: the one its variables name, if any
            try:
                known = jg.load_recording(path).meta.get("cwru")
            except jg.ParameterError:
                known = None
            if known is None:
                print(f"{path.name}: skipped: not a CWRU record", file=sys.stderr)
                continue
            info = catalogue_info(jg.cwru_record(known["record"]))
        geometry, channel = END_BEARING[info["bearing"]]
        rec = jg.load_recording(path, channel=channel)
        x = to_feature_rate(rec.accel, rec.fs)
        shaft = rec.shaft_hz or jg.diagnostics.CWRU_LOAD_RPM[info["load_hp"]] / 60.0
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


def prewhiten(x: np.ndarray) -> np.ndarray:
    """Cepstral pre-whitening, ``irfft(X / |X|)`` (Sawalhi & Randall 2011): the transfer
    path's smooth colouring and the gain go, the timing of the impacts stays."""
    spec = np.fft.rfft(x - x.mean())
    mag = np.abs(spec)
    return np.fft.irfft(spec / np.maximum(mag, 1e-12 * mag.max() + 1e-300), n=x.size)


#: offsets [shaft orders] of the SES samples around each fault line (`family_windows`)
WINDOW_ORDERS = np.arange(-40, 41) * 0.025


def family_windows(x, fs: float, geometry, shaft_hz: float) -> np.ndarray:
    """The CNN's input: the SES of the wide band, raw and cepstrally pre-whitened, in dB
    above its median (clipped to -5..30 dB, /10), sampled at +-1 shaft order around h x
    BPFO, BPFI and 2xBSF (h = 1..3): shape (2 x 9, 81), the same layout for any bearing
    (an order axis alone would put a 6203's lines elsewhere than a 6205's)."""
    import scipy.ndimage

    import jaxgear as jg

    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    speed = refine_speed(x, fs, shaft_hz)
    ff = {k: float(v) for k, v in jg.fault_frequencies(geometry, speed).as_dict().items()}
    out = []
    for xx in (x, prewhiten(x)):
        f, s = _ses(xx, fs, (fs / 24, 0.45 * fs))
        s = scipy.ndimage.maximum_filter1d(s, 3)  # a line between two bins still counts
        for key in FAMILY_KEYS.values():
            for h in range(1, HARMONICS + 1):
                fr = h * ff[key] + WINDOW_ORDERS * speed
                med = np.median(s[(f > fr[0] - speed) & (f < fr[-1] + speed)])
                db = 10 * np.log10(np.maximum(np.interp(fr, f, s), 1e-300) / med)
                out.append(np.clip(db, -5.0, 30.0) / 10.0)
    return np.stack(out).astype(np.float32)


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
#: feature groups (a feature's group is its name's prefix): ``lines`` fault-family line
#: levels and sidebands, ``shaft`` the 1x/2x shaft lines of the SES, ``impulsive``
#: kurtosis and crest factor, ``energy`` relative band energies, ``rel`` each family's
#: score above the best other family's and the BPFI sidebands above the shaft line
GROUPS = ("lines", "shaft", "impulsive", "energy", "rel")
#: the candidate feature sets (chosen among on simulated validation, with the classifier).
#: ``invariant`` leaves out what the simulator does not model and the measured records
#: show in every class: band energies (they follow the transfer path's resonances; the
#: feature whose simulated and measured distributions differ most, docs/sim2real_gap.json)
#: and the absolute shaft lines (unbalance, misalignment); it adds the family contrasts
CANDIDATE_SETS = {
    "all": ("lines", "shaft", "impulsive", "energy"),
    "invariant": ("lines", "impulsive", "rel"),
}
FEATURE_SETS = CANDIDATE_SETS["all"]  # every group but the contrasts (the previous design)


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
            group = "shaft" if name in ("shaft", "2xshaft") else "lines"
            out[f"{group}.{tag}.{name}"] = db
        for fam, key in FAMILY_KEYS.items():
            vals = [max(lv[f"{h}x{key}"], 0.0) for h in range(1, HARMONICS + 1)]
            out[f"lines.{tag}.score_{fam}"] = float(np.mean(vals))
        # BPFI's shaft sidebands above the shaft line itself: an inner-race fault is
        # modulated by the shaft, a shaft line alone (unbalance) is not
        sb = 0.5 * (lv["bpfi-shaft"] + lv["bpfi+shaft"])
        out[f"rel.{tag}.inner_sidebands"] = sb - lv["shaft"]
    for fam in FAMILY_KEYS:
        out[f"lines.max.score_{fam}"] = max(out[f"lines.{t}.score_{fam}"] for t in bands)
    # each family against the strongest other one (dB): which family dominates, whatever
    # the level of the background
    for tag in (*bands, "max"):
        sc = {fam: out[f"lines.{tag}.score_{fam}"] for fam in FAMILY_KEYS}
        for fam in FAMILY_KEYS:
            out[f"rel.{tag}.{fam}"] = sc[fam] - max(v for k, v in sc.items() if k != fam)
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
#: the transfer-path parameter the simulated validation is shifted by (`validation_folds`)
DOMAIN_VAR = "blocks.de.res_k"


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


def store_path(spec: str, cache: pathlib.Path) -> pathlib.Path:
    """The cached store of ``spec``: named by the SHA-256 of its canonical form, so
    comments and spelling do not count, every value does."""
    import jaxgear as jg

    digest = hashlib.sha256(jg.parse_dataset_spec(spec).canonical.encode()).hexdigest()[:16]
    return cache / f"sim2real_{digest}.zarr"


def build_training_set(spec: str, cache: pathlib.Path, chunk: int | None, progress: bool):
    """Build the store of ``spec`` under ``cache`` (`store_path`), or reuse a complete
    one. Returns (store path, seconds spent building, reused)."""
    import jaxgear as jg

    store = store_path(spec, cache)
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


def shaft_modulation(x: np.ndarray, fs: float, shaft_hz: float, rng, depth=SHAFT_AM_RANGE):
    """``x`` amplitude-modulated at 1x and 2x the shaft speed: ``x (1 + m1 cos(w t + p1)
    + m2 cos(2 w t + p2))``, depths log-uniform in ``depth``, phases uniform (the rotor
    unbalance and misalignment the simulated rig lacks; see `SHAFT_AM_RANGE`)."""
    if depth is None or depth[1] <= 0:
        return x
    t = np.arange(x.size) / fs
    m = np.exp(rng.uniform(*np.log(depth), size=2))
    ph = rng.uniform(0, 2 * np.pi, size=2)
    w = 2 * np.pi * shaft_hz
    return x * (1 + m[0] * np.cos(w * t + ph[0]) + m[1] * np.cos(2 * w * t + ph[1]))


def simulated_features(store: pathlib.Path, piece_s: float, seed: int = 0,
                       shaft_am=SHAFT_AM_RANGE, windows: list | None = None):  # fmt: skip
    """Feature rows of every solved sample of ``store``: each stored channel
    (``de.res_y``, ``fe.res_y``) is one view, labelled with the fault of its own
    bearing and analysed with that bearing's geometry; pieces of ``piece_s`` seconds,
    a random sensor gain each (``windows``, a list: each piece's `family_windows` are
    appended to it, for the CNN). Returns (rows, labels, sample index of each row, view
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
                p = shaft_modulation(p, fs, float(speed[i]), rng, shaft_am)
                rows.append(features(gain * p, fs, geometry, float(speed[i])))
                if windows is not None:
                    windows.append(family_windows(gain * p, fs, geometry, float(speed[i])))
                y.append(str(labels[i]))
                group.append(int(i))
                view.append(block)
    return rows, np.array(y), np.array(group), np.array(view), int(np.sum(~ok))


# ----------------------------------------------------------------------- classifiers


def classifiers(seed: int = 0) -> dict:
    """The candidate classifiers, hyper-parameters fixed a priori (library defaults
    or textbook values; none tuned on any data). The forest has 1000 trees: more trees
    only lower the variance of its votes, and at 300 the measured accuracy of the same
    design moved by 0.12 between forest seeds (0.50-0.62, docs/sim2real.json of stop
    24), a spread that the report's `seed_spread_on_measured` must not hide."""
    from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return {
        "forest": RandomForestClassifier(
            n_estimators=1000, min_samples_leaf=2, class_weight="balanced", random_state=seed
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


def validation_folds(group, domain=None, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Held-out folds of the simulated rows, split by sample (a sample's pieces stay
    together). With ``domain`` (a per-row value of the transfer path, e.g. the resonance
    stiffness): two *shifted* folds, train below its median and validate above, then the
    reverse: a transfer path the classifier has not seen, as a measured machine's is.
    Without: one random 25 % of the samples (stratified by class is left to the caller's
    balance; the spec's grid balances the classes)."""
    ids = np.unique(group)
    if domain is not None:
        per = np.array([domain[group == g][0] for g in ids])
        lo = ids[per <= np.median(per)]
        a = np.isin(group, lo)
        return [(a, ~a), (~a, a)]
    rng = np.random.default_rng(seed)
    va = rng.permutation(ids)[: max(1, len(ids) // 4)]
    b = np.isin(group, va)
    return [(~b, b)]


def train(rows, y, group, *, classifier: str = "auto", sets="auto", domain=None, seed: int = 0):
    """Fit on simulated rows only. ``classifier`` and ``sets`` (a `CANDIDATE_SETS` name,
    a tuple of `GROUPS`, or ``auto``): each ``auto`` is chosen by the mean balanced
    accuracy on the simulated `validation_folds` (shifted by ``domain`` when given),
    then refitted on every simulated row. Returns (model, names, chosen
    ``"set/classifier"``, {candidate: simulated validation balanced accuracy})."""
    from sklearn.base import clone
    from threadpoolctl import threadpool_limits

    cands = classifiers(seed)
    if sets == "auto":
        set_cands = CANDIDATE_SETS
    elif isinstance(sets, str):
        set_cands = {sets: CANDIDATE_SETS[sets]}
    else:
        set_cands = {"+".join(sets): tuple(sets)}
    clf_cands = [c for c in cands if classifier in ("auto", c)]
    lab, counts = np.unique([y[group == g][0] for g in np.unique(group)], return_counts=True)
    val = {}
    with threadpool_limits(1):  # a shared 2-core machine: no oversubscription
        if counts.min() >= 4 and (len(set_cands) > 1 or len(clf_cands) > 1):
            folds = validation_folds(group, domain, seed)
            for sname, groups in set_cands.items():
                X = feature_matrix(rows, feature_names(rows, groups))
                for cname in clf_cands:
                    acc = []
                    for tr, va in folds:
                        m = clone(cands[cname]).fit(X[tr], y[tr])
                        acc.append(balanced_accuracy(y[va], m.predict(X[va])))
                    val[f"{sname}/{cname}"] = round(float(np.mean(acc)), 4)
        if val:
            chosen = max(val, key=val.get)
        else:
            assert classifier != "auto" and not (sets == "auto" and len(set_cands) > 1), (
                "auto needs at least 4 simulated signals of each class")
            chosen = f"{next(iter(set_cands))}/{classifier}"
        sname, cname = chosen.rsplit("/", 1)
        names = feature_names(rows, set_cands[sname])
        model = clone(cands[cname]).fit(feature_matrix(rows, names), y)
    return model, names, chosen, val


# ------------------------------------------------------------- 1-D CNN (``--cnn``)

#: the CNN's hyper-parameters, fixed a priori (not tuned on any data): two convolutions
#: of 16 channels (kernel 5, max-pool 2) over each window, a 32-unit hidden layer, AdamW
#: (1e-3, weight decay 1e-3), 60 epochs of batches of 64, class-balanced loss, each batch
#: shifted by -1..1 bins (0.025 orders: speed error)
CNN = {"channels": 16, "hidden": 32, "lr": 1e-3, "weight_decay": 1e-3, "epochs": 60, "batch": 64}


def fit_cnn(X: np.ndarray, y, seed: int = 0):
    """A small 1-D CNN (equinox, optax) on `family_windows` ``X`` (n, 18, 81), labels
    ``y``; float32. Returns the trained model (a callable on one window stack)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import optax

    class Net(eqx.Module):
        convs: list
        head: eqx.nn.MLP

        def __init__(self, key, c_in, length):
            k = jax.random.split(key, 3)
            c = CNN["channels"]
            conv = dict(kernel_size=5, padding=2, dtype=jnp.float32)
            self.convs = [eqx.nn.Conv1d(c_in, c, key=k[0], **conv),
                          eqx.nn.Conv1d(c, c, key=k[1], **conv)]  # fmt: skip
            self.head = eqx.nn.MLP((length // 4) * c, len(CLASSES), CNN["hidden"], 1,
                                   key=k[2], dtype=jnp.float32)  # fmt: skip

        def __call__(self, x):
            for conv in self.convs:
                x = jax.nn.relu(conv(x))
                x = x.reshape(x.shape[0], -1, 2).max(-1)  # max-pool 2
            return self.head(x.reshape(-1))

    yi = np.array([CLASSES.index(c) for c in y])
    X = np.asarray(X, np.float32)[..., : X.shape[-1] - X.shape[-1] % 4]
    net = Net(jax.random.PRNGKey(seed), X.shape[1], X.shape[-1])
    opt = optax.adamw(CNN["lr"], weight_decay=CNN["weight_decay"])
    state = opt.init(eqx.filter(net, eqx.is_array))
    weight = len(yi) / (len(CLASSES) * np.maximum(np.bincount(yi, minlength=len(CLASSES)), 1))

    @eqx.filter_jit
    def step(net, state, xb, yb, wb):
        def loss(m):
            ce = optax.softmax_cross_entropy_with_integer_labels(jax.vmap(m)(xb), yb)
            return jnp.mean(wb * ce)

        grads = eqx.filter_grad(loss)(net)
        updates, state = opt.update(grads, state, eqx.filter(net, eqx.is_array))
        return eqx.apply_updates(net, updates), state

    rng = np.random.default_rng(seed)
    b = min(CNN["batch"], len(yi))
    for _ in range(CNN["epochs"]):
        order = rng.permutation(len(yi))
        for k in range(0, len(yi) - b + 1, b):
            ix = order[k : k + b]
            xb = np.roll(X[ix], int(rng.integers(-1, 2)), axis=-1)
            net, state = step(net, state, jnp.asarray(xb), jnp.asarray(yi[ix]),
                              jnp.asarray(weight[yi[ix]], dtype=jnp.float32))  # fmt: skip
    return net


def predict_cnn(net, X: np.ndarray) -> np.ndarray:
    import jax

    X = np.asarray(X, np.float32)
    logits = jax.jit(jax.vmap(net))(X[..., : X.shape[-1] - X.shape[-1] % 4])
    return np.array(CLASSES)[np.argmax(np.asarray(logits), axis=-1)]


def cnn_comparison(W, y, group, domain, measured, mwins) -> dict:
    """The CNN against the chosen sklearn design: its balanced accuracy on the same
    shifted simulated folds, then (trained on every simulated piece) its measured
    report, information only."""
    folds = validation_folds(group, domain)
    val = [balanced_accuracy(y[va], predict_cnn(fit_cnn(W[tr], y[tr]), W[va])) for tr, va in folds]
    net = fit_cnn(W, y)
    my = [info["label"] for (_, info, ps, *_) in measured for _ in ps]
    pred = np.concatenate([predict_cnn(net, w) for w in mwins])
    return {"input": "family_windows: SES raw and pre-whitened, +-1 order around 3 harmonics "
            "of BPFO, BPFI, 2xBSF (18 x 81)", "hyper_parameters": CNN,
            "sim_validation_balanced_accuracy": round(float(np.mean(val)), 4),
            "measured_info_only": report(my, pred)}  # fmt: skip


# ------------------------------------------------------------ domain gap, ablation


def domain_gap(rows, y, mrows, my, names) -> dict:
    """How far apart the simulated and the measured distributions of each feature are,
    per class: the medians and the shift ``|2 AUC - 1|`` (0: the same distribution, 1:
    disjoint; AUC of telling a measured piece from a simulated one by that feature
    alone). Sorted by the mean shift over the classes, largest first. A measurement
    of the gap only: nothing is chosen from it."""
    from sklearn.metrics import roc_auc_score

    S, M = feature_matrix(rows, names), feature_matrix(mrows, names)
    y, my = np.asarray(y), np.asarray(my)
    out = {}
    for j, name in enumerate(names):
        per = {}
        for c in CLASSES:
            s, m = S[y == c, j], M[my == c, j]
            if not (s.size and m.size):
                continue
            auc = roc_auc_score(np.r_[np.zeros(s.size), np.ones(m.size)], np.r_[s, m])
            per[c] = {"sim_median": round(float(np.median(s)), 2),
                      "measured_median": round(float(np.median(m)), 2),
                      "shift": round(abs(2 * auc - 1), 3)}  # fmt: skip
        out[name] = {"mean_shift": round(float(np.mean([v["shift"] for v in per.values()])), 3),
                     "per_class": per}  # fmt: skip
    return dict(sorted(out.items(), key=lambda kv: -kv[1]["mean_shift"]))


#: randomised quantities of the spec for the ablation: name -> (dataset variable, log
#: scale); a (sample, bearing) variable is read at the sensor's bearing
ABLATION = {
    "speed": ("shaft_hz", False),
    "load (vertical)": ("blocks.de.load_y", False),
    "load (horizontal)": ("blocks.de.load_x", False),
    "fault size": ("fault_width", False),
    "ball fault depth (its own range)": ("fault_depth", True),
    "transfer path: resonance stiffness": ("blocks.de.res_k", True),
    "transfer path: resonance damping": ("blocks.de.res_c", True),
    "housing stiffness (vertical)": ("blocks.de.ped_ky", True),
    "excitation (force_psd)": ("operating.force_psd", True),
    "sensor noise": ("noise_std", True),
    "slip": ("blocks.de.slip_fraction", False),
    "clearance / preload": ("blocks.de.geometry.clearance", False),
}


def ablation(ds, rows, y, group, chosen: str, mrows, my, *, plain_rows=None, seed=0) -> dict:
    """Which randomisation matters: the ``chosen`` (``set/classifier``) design trained on
    a *narrow* fleet for one quantity at a time, everything else still randomised.

    A random 25 % of the simulated samples is held out (full ranges: the simulated
    validation). Of the rest, the half whose value of the quantity lies nearest its
    median is the narrow arm (fault size: faulty samples only, the healthy ones kept;
    outer-race position: only 6 o'clock outer faults, then a random subset of the
    same size as every arm; ball fault depth: ball faults only, the others kept); the
    reference is random halves (3 draws). Each arm
    reports its simulated-validation and (information only) measured balanced
    accuracy. ``plain_rows``: the same pieces featurised without the shaft-rate
    modulation, for its arm. No arm's result chooses anything."""
    from sklearn.base import clone
    from threadpoolctl import threadpool_limits

    sname, cname = chosen.split("/")
    names = feature_names(rows, CANDIDATE_SETS[sname])
    X, XM = feature_matrix(rows, names), feature_matrix(mrows, names)
    y, my = np.asarray(y), np.asarray(my)
    rng = np.random.default_rng(seed)
    ids = np.unique(group)
    va = np.isin(group, rng.permutation(ids)[: len(ids) // 4])
    pool = np.flatnonzero(~va)
    half = pool.size // 2
    faulty = y != "none"

    def value(var):
        v = ds[var].values
        return (v[:, list(ds["bearing"].values).index("de")] if v.ndim == 2 else v)[group]

    def arm(keep, Xtr=X):
        idx = rng.permutation(np.flatnonzero(keep & ~va))[:half]
        with threadpool_limits(1):
            m = clone(classifiers(seed)[cname]).fit(Xtr[idx], y[idx])
        return {"sim_validation": round(balanced_accuracy(y[va], m.predict(X[va])), 4),
                "measured_info_only": round(balanced_accuracy(my, m.predict(XM)), 4)}  # fmt: skip

    def narrow(v, log):
        v = np.log(v) if log else np.asarray(v, dtype=float)
        d = np.abs(v - np.nanmedian(v[pool]))
        return d <= np.nanmedian(d[pool])  # NaN (not applicable) is False

    ref = [arm(np.ones(len(y), bool)) for _ in range(3)]
    out = {"random_half": {k: round(float(np.mean([r[k] for r in ref])), 4) for k in ref[0]},
           "random_half_std": {k: round(float(np.std([r[k] for r in ref])), 4) for k in ref[0]},
           "train_pieces": half, "validation_pieces": int(va.sum()), "narrow": {}}  # fmt: skip
    for q, (var, log) in ABLATION.items():
        if var not in ds:
            continue
        v = value(var)
        if var == "fault_width":  # faulty samples only, the healthy ones kept
            keep = ~faulty | narrow(np.where(faulty, v, np.nan), log)
        elif var == "fault_depth":  # ball faults only: a race's depth is its geometry's
            ball = y == "ball"
            keep = ~ball | narrow(np.where(ball, v, np.nan), log)
        else:
            keep = narrow(v, log)
        out["narrow"][q] = arm(keep)
    ang = value("fault_angle")
    out["narrow"]["outer-race position (6 o'clock only)"] = arm((y != "outer") | (ang < -1.5))
    if plain_rows is not None:  # the shaft-rate modulation off in training
        out["narrow"]["no shaft-rate modulation"] = arm(
            np.ones(len(y), bool), feature_matrix(plain_rows, names))
    return out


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
        # what the record's envelope shows, whatever the classifier: each family's line
        # score (median over the pieces) and in how many pieces each family is the
        # strongest (a description of the data; it chooses nothing)
        score = {f: [x[f"lines.max.score_{f}"] for x in r] for f in FAMILY_KEYS}
        strongest = [max(FAMILY_KEYS, key=lambda f, k=k: score[f][k]) for k in range(len(r))]
        per_record.append({"file": fname, "label": info["label"], "bearing": info["bearing"],
                           "geometry": geo, "size_in": info["size_in"],
                           "position": info["position"], "pieces": len(ps),
                           "predicted": counts,
                           "family_score_median_db": {
                               f: round(float(np.median(v)), 1) for f, v in score.items()},
                           "strongest_family": {f: strongest.count(f) for f in FAMILY_KEYS},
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


def envelope_reading(per_record: list) -> dict:
    """Of the faulty measured pieces, how many have their own family's lines as the
    strongest (`evaluate`'s ``strongest_family``), and the records where another
    family's are (in most pieces): a line-based classifier trained on physics reads
    those as the other family. A description of the measured data, after the test."""
    faulty = [r for r in per_record if r["label"] != "none"]
    other = {r["file"]: max(r["strongest_family"], key=r["strongest_family"].get)
             for r in faulty
             if 2 * r["strongest_family"][r["label"]] < r["pieces"]}  # fmt: skip
    return {"faulty_pieces": sum(r["pieces"] for r in faulty),
            "strongest_family_is_the_label": sum(r["strongest_family"][r["label"]]
                                                 for r in faulty),
            "records_read_as_another_family": other}  # fmt: skip


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", required=True, type=pathlib.Path, help="folder of CWRU .mat files")
    ap.add_argument("--rig", default="cwru-fitted", choices=("cwru", "cwru-fitted"))
    ap.add_argument("--json", type=pathlib.Path, help="write the JSON report here too")
    ap.add_argument("--samples", type=int, default=None, help="simulated signals (spec: 512)")
    ap.add_argument("--piece-s", type=float, default=0.5, help="piece length [s]")
    ap.add_argument("--sim-duration", type=float, default=None,
                    help="seconds per simulated signal (default: one piece)")  # fmt: skip
    ap.add_argument("--dt", type=float, default=None, help="integration step [s] (spec: 6e-6)")
    ap.add_argument("--chunk", type=int, default=None, help="samples per chunk (spec: 16)")
    # (not JAXGEAR_CACHE: that one switches the XLA cache off with 0, as the README says)
    cache = pathlib.Path(os.environ.get("JAXGEAR_SIM2REAL_CACHE", "~/.cache/jaxgear")).expanduser()
    ap.add_argument("--cache", type=pathlib.Path, default=cache,
                    help="where the training store is kept, by spec hash (default "
                    "~/.cache/jaxgear, or $JAXGEAR_SIM2REAL_CACHE)")  # fmt: skip
    ap.add_argument(
        "--classifier", default="auto", choices=("auto", "forest", "boosting", "logistic")
    )
    ap.add_argument("--features", default="auto", choices=("auto", *CANDIDATE_SETS),
                    help="feature set (auto: chosen on simulated validation)")  # fmt: skip
    ap.add_argument("--ablation", action="store_true",
                    help="also the randomisation ablation (narrow fleets)")  # fmt: skip
    ap.add_argument("--cnn", action="store_true",
                    help="also a small 1-D CNN on the SES around the fault lines")  # fmt: skip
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
    wins = [] if a.cnn else None
    rows, y, group, _, failed = simulated_features(store, a.piece_s, windows=wins)
    ds = jg.open_dataset(store)
    domain = ds[DOMAIN_VAR].values[group] if DOMAIN_VAR in ds else None
    model, names, chosen, val = train(rows, y, group, classifier=a.classifier,
                                      sets=a.features, domain=domain)  # fmt: skip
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
    for cand in val:  # information only: each other candidate's measured accuracy
        if cand != chosen:
            sname, cname = cand.split("/")
            m, nm, _, _ = train(rows, y, group, classifier=cname, sets=sname)
            others[cand] = evaluate(m, nm, measured, mrows)[0]
    # information: the chosen design with other classifier seeds (how much of a measured
    # difference between designs is the forest's own randomness)
    sname, cname = chosen.split("/")
    spread = {}
    for s in range(1, 5):
        m, nm, _, _ = train(rows, y, group, classifier=cname, sets=sname, seed=s)
        spread[s] = evaluate(m, nm, measured, mrows)[0]
    spread = {"seeds": [0, *spread], "accuracy": [result["accuracy"]] + [
        v["accuracy"] for v in spread.values()], "ball": [result["per_class"]["ball"]] + [
        v["per_class"]["ball"] for v in spread.values()]}  # fmt: skip
    my = [info["label"] for (_, info, ps, *_) in measured for _ in ps]
    flat = [r for rs in mrows for r in rs]
    gap = domain_gap(rows, y, flat, my, feature_names(rows, GROUPS))
    cnn = None
    if a.cnn:  # information: the choice above is the sklearn pair's (see the report)
        mwins = [np.array([family_windows(p, FS, jg.bearing(geo), shaft) for p in ps])
                 for _, _, ps, geo, shaft in measured]  # fmt: skip
        cnn = cnn_comparison(np.array(wins), y, group, domain, measured, mwins)
        cnn["better_than_chosen_on_sim_validation"] = (
            cnn["sim_validation_balanced_accuracy"] > val.get(chosen, 0.0))
    abl = None
    if a.ablation:
        plain, *_ = simulated_features(store, a.piece_s, shaft_am=None)
        abl = ablation(ds, rows, y, group, chosen, flat, my, plain_rows=plain)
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
        "classifier": chosen.split("/")[1],
        "features": chosen.split("/")[0],
        "sim_validation": (
            f"mean balanced accuracy of two folds shifted by {DOMAIN_VAR} (train below "
            "its median, validate above, and back)" if domain is not None
            else "balanced accuracy on a random 25 % of the samples"),
        "sim_validation_balanced_accuracy": val,
        "augmentation": {"gain": list(GAIN_RANGE), "shaft_am_depth": list(SHAFT_AM_RANGE)},
        "n_features": len(names),
        "piece_s": a.piece_s,
        "feature_rate_hz": FS,
        "test": result,
        "subsets": subsets(per_record),
        "envelope_reading": envelope_reading(per_record),
        "records": per_record,
        "ablation": abl,
        "cnn": cnn,
        "domain_gap": gap,
        "seed_spread_on_measured": spread,
        "other_candidates_on_measured": {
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
