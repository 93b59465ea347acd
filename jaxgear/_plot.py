"""Figures: the time signal, its PSD and its squared envelope spectrum (matplotlib)."""

from __future__ import annotations

import numpy as np

from ._kinematics import FaultFrequencies
from ._spectra import squared_envelope_spectrum, welch_psd

LINE_STYLES = {
    "ftf": ("FTF", "tab:gray"),
    "bpfo": ("BPFO", "tab:red"),
    "bpfi": ("BPFI", "tab:blue"),
    "bsf": ("BSF", "tab:olive"),
    "2xbsf": ("2xBSF", "tab:green"),
}


def plot_signal(accel, fs: float, freqs: FaultFrequencies, band, path: str, title: str = ""):
    """Save a 3-panel figure: time signal, PSD (dB), SES of ``band`` with fault lines.

    Args:
        accel: acceleration [m/s^2]. fs: sample rate [Hz].
        freqs: fault frequencies to mark. band: (low, high) [Hz] for the envelope.
        path: output image path (the format follows the extension).
    """
    import matplotlib

    matplotlib.use("Agg")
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
    fe, s = squared_envelope_spectrum(x, fs, band)
    d = freqs.as_dict()
    fmax = min(fe[-1], 3.2 * max(d["bpfi"], d["2xbsf"]))
    keep = fe <= fmax
    ax[2].plot(fe[keep], np.asarray(s)[keep], lw=0.7, color="k")
    for key, (label, color) in LINE_STYLES.items():
        for h in (1, 2, 3):
            if h * d[key] <= fmax:
                ax[2].axvline(
                    h * d[key],
                    color=color,
                    ls="--",
                    lw=0.8,
                    alpha=0.8,
                    label=label if h == 1 else None,
                )
    ax[2].set(
        xlabel="frequency [Hz]",
        ylabel="squared envelope spectrum",
        title=f"SES of {band[0]:.0f}-{band[1]:.0f} Hz, shaft {d['shaft']:.2f} Hz",
    )
    ax[2].legend(loc="upper right", ncol=5, fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
