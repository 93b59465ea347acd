"""Figures: the time signal, its PSD and its squared envelope spectrum (matplotlib)."""

from __future__ import annotations

import numpy as np

from .._physics.kinematics import FaultFrequencies
from ._spectra import squared_envelope_spectrum, welch_psd

LINE_STYLES = {
    "ftf": ("FTF", "tab:gray"),
    "bpfo": ("BPFO", "tab:red"),
    "bpfi": ("BPFI", "tab:blue"),
    "bsf": ("BSF", "tab:olive"),
    "2xbsf": ("2xBSF", "tab:green"),
}


def figure_formats() -> set[str]:
    """File extensions matplotlib can write (png, pdf, svg, ...), lower case; pgf only
    where the LaTeX engine matplotlib's pgf backend runs (``pgf.texsystem``) is installed."""
    import shutil

    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase

    formats = {k.lower() for k in FigureCanvasBase.get_supported_filetypes()}
    if shutil.which(matplotlib.rcParams["pgf.texsystem"]) is None:
        formats.discard("pgf")
    return formats


def _save(fig, path: str, fmt: str | None) -> None:
    """Save ``fig`` to ``path`` in ``fmt`` (default: ``path``'s extension), and close it."""
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=110, format=fmt)
    finally:
        plt.close(fig)


def _ses_panel(ax, x, fs, band, freqs: FaultFrequencies, sidebands: bool = False):
    """SES of ``band`` with fundamentals (solid), harmonics (dotted) and, optionally,
    the BPFI +- shaft and 2xBSF +- FTF sidebands (dashed)."""
    fe, s = squared_envelope_spectrum(np.asarray(x), fs, band)
    d = freqs.as_dict()
    fmax = min(fe[-1], 3.3 * max(d["bpfi"], d["2xbsf"]))
    keep = fe <= fmax
    ax.plot(fe[keep], np.asarray(s)[keep], lw=0.7, color="k")
    for key, (label, color) in LINE_STYLES.items():
        for h in (1, 2, 3):
            if h * d[key] <= fmax:
                ax.axvline(
                    h * d[key],
                    color=color,
                    ls="-" if h == 1 else ":",
                    lw=0.9,
                    alpha=0.8,
                    label=label if h == 1 else None,
                )
    if sidebands:
        for side in (-1, 1):
            ax.axvline(d["bpfi"] + side * d["shaft"], color="tab:blue", ls="--", lw=0.6)
            ax.axvline(d["2xbsf"] + side * d["ftf"], color="tab:green", ls="--", lw=0.6)
    ax.set(xlabel="frequency [Hz]", ylabel="squared envelope spectrum")
    ax.legend(loc="upper right", ncol=5, fontsize=8)


def plot_signal(
    accel,
    fs: float,
    freqs: FaultFrequencies,
    band,
    path: str,
    title: str = "",
    fmt: str | None = None,
):
    """Save a 3-panel figure: time signal, PSD (dB), SES of ``band`` with fault lines.

    Args:
        accel: acceleration [m/s^2]. fs: sample rate [Hz].
        freqs: fault frequencies to mark. band: (low, high) [Hz] for the envelope.
        path: output image path (the format follows the extension, or ``fmt``).
    """
    import matplotlib.pyplot as plt

    x = np.asarray(accel)
    t = np.arange(x.size) / fs
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), constrained_layout=True)
    show = t <= min(t[-1], 0.2)
    ax[0].plot(t[show] * 1e3, x[show], lw=0.6)
    ax[0].set(xlabel="time [ms]", ylabel="acceleration [m/s$^2$]", title=title or "signal")
    f, p = welch_psd(x, fs, nperseg=min(4096, x.size))
    ax[1].plot(f / 1e3, 10 * np.log10(np.asarray(p) + 1e-30), lw=0.7)
    ax[1].axvspan(
        band[0] / 1e3, band[1] / 1e3, color="tab:orange", alpha=0.15, label="envelope band"
    )
    ax[1].set(xlabel="frequency [kHz]", ylabel="PSD [dB re 1 (m/s$^2$)$^2$/Hz]")
    ax[1].legend(loc="upper right")
    d = freqs.as_dict()
    _ses_panel(ax[2], x, fs, band, freqs)
    ax[2].set(title=f"SES of {band[0]:.0f}-{band[1]:.0f} Hz, shaft {d['shaft']:.2f} Hz")
    _save(fig, path, fmt)


def plot_diagnosis(
    x,
    fs: float,
    diagnosis,
    kurtogram,
    freqs: FaultFrequencies,
    path: str,
    title: str = "",
    fmt: str | None = None,
):
    """Save a 3-panel figure: kurtogram map with the chosen band, PSD, and the SES of
    the chosen band with fault lines (solid), harmonics and sidebands (dotted)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(9, 10), constrained_layout=True)
    nmax = max(len(r) for r in kurtogram.kurtosis)
    grid = np.full((len(kurtogram.levels), nmax), np.nan)
    for i, row in enumerate(kurtogram.kurtosis):
        grid[i] = (
            np.repeat(row, nmax // len(row))
            if nmax % len(row) == 0
            else np.interp(np.linspace(0, len(row) - 1, nmax), np.arange(len(row)), row)
        )
    im = ax[0].imshow(
        grid,
        aspect="auto",
        origin="upper",
        cmap="viridis",
        extent=(0, fs / 2e3, len(kurtogram.levels) - 0.5, -0.5),
    )
    ax[0].set_yticks(range(len(kurtogram.levels)), [f"{lv:g}" for lv in kurtogram.levels])
    lo, hi = diagnosis.band_hz
    ax[0].axvspan(lo / 1e3, hi / 1e3, fill=False, ec="r", lw=1.5)
    ax[0].set(xlabel="frequency [kHz]", ylabel="level", title=title or "fast kurtogram")
    fig.colorbar(im, ax=ax[0], label="envelope kurtosis")
    f, p = welch_psd(np.asarray(x), fs, nperseg=min(4096, len(x)))
    ax[1].plot(f / 1e3, 10 * np.log10(np.asarray(p) + 1e-30), lw=0.7)
    ax[1].axvspan(lo / 1e3, hi / 1e3, color="tab:orange", alpha=0.15, label="chosen band")
    ax[1].set(xlabel="frequency [kHz]", ylabel="PSD [dB]")
    ax[1].legend(loc="upper right")
    _ses_panel(ax[2], x, fs, diagnosis.band_hz, freqs, sidebands=True)
    ax[2].set(title=f"verdict: {diagnosis.verdict} (margin {diagnosis.margin_db:.1f} dB)")
    _save(fig, path, fmt)


def plot_psd_comparison(a, b, fs: float, path: str, labels=("a", "b"), nperseg: int = 2048):
    """Save the Welch PSDs of two signals in dB, and their difference."""
    import matplotlib.pyplot as plt

    f, pa = welch_psd(np.asarray(a), fs, nperseg)
    _, pb = welch_psd(np.asarray(b), fs, nperseg)
    da, db = 10 * np.log10(np.asarray(pa) + 1e-30), 10 * np.log10(np.asarray(pb) + 1e-30)
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
    ax[0].plot(f / 1e3, da, lw=0.7, label=labels[0])
    ax[0].plot(f / 1e3, db, lw=0.7, label=labels[1])
    ax[0].set(ylabel="PSD [dB]")
    ax[0].legend()
    ax[1].plot(f / 1e3, db - da, lw=0.7, color="k")
    ax[1].set(xlabel="frequency [kHz]", ylabel=f"{labels[1]} - {labels[0]} [dB]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_order_diagnosis(
    x,
    fs: float,
    angle,
    diagnosis,
    path: str,
    title: str = "",
    fmt: str | None = None,
):
    """Save a 3-panel figure of an order-domain diagnosis (`diagnose_orders`): the
    shaft speed over the record (from ``angle``), the order-domain SES of the chosen
    band with the fault orders (fundamental solid, harmonics dotted), and the plain
    (time-domain) SES of the same band with the fault lines at the mean speed, which
    a changing speed smears.

    Args:
        x: acceleration at the samples ``angle`` covers [m/s^2]. fs: sample rate [Hz].
        angle: the tracked shaft's angle at each sample [rad].
        diagnosis: the `OrderDiagnosis` of ``x``.
    """
    import matplotlib.pyplot as plt

    from ._orders import order_envelope_spectrum

    x, angle = np.asarray(x, dtype=float), np.asarray(angle, dtype=float)
    d = diagnosis
    fo = d.fault_orders
    t = np.arange(x.size) / fs
    fig, ax = plt.subplots(3, 1, figsize=(9, 10), constrained_layout=True)
    speed = np.gradient(angle, t) / (2 * np.pi)
    ax[0].plot(t, speed, lw=0.8)
    ax[0].set(xlabel="time [s]", ylabel="shaft speed [Hz]", title=title or "tracked shaft speed")
    top = 3.3 * max(fo["bpfi"], fo["2xbsf"])
    orders, ses = order_envelope_spectrum(x, fs, angle, d.band_hz, max_order=top + 1.0)
    means = d.speed["mean_hz"]
    for a, (axis, spec, unit, scale) in zip(
        ax[1:],
        (
            (orders, np.asarray(ses), "order [1/rev]", 1.0),
            (*squared_envelope_spectrum(x, fs, d.band_hz), "frequency [Hz]", means),
        ),
    ):
        axis = np.asarray(axis)
        keep = axis <= top * scale
        a.plot(axis[keep], np.asarray(spec)[keep], lw=0.7, color="k")
        for key, (label, color) in LINE_STYLES.items():
            for h in (1, 2, 3):
                if h * fo[key] <= top:
                    a.axvline(
                        h * fo[key] * scale,
                        color=color,
                        ls="-" if h == 1 else ":",
                        lw=0.9,
                        alpha=0.8,
                        label=label if h == 1 else None,
                    )
        a.set(xlabel=unit, ylabel="squared envelope spectrum")
        a.legend(loc="upper right", ncol=5, fontsize=8)
    lo, hi = d.band_hz
    ax[1].set(title=f"order-domain SES of {lo:.0f}-{hi:.0f} Hz: verdict {d.verdict} "
              f"({d.confidence}, margin {d.margin_db:.1f} dB)")
    ax[2].set(title=f"time-domain SES of the same band; fault lines at the mean speed "
              f"{means:.2f} Hz")
    _save(fig, path, fmt)
