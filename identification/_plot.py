"""Figure of a fit: measured vs initial vs fitted PSD, and the loss history."""

from __future__ import annotations

import numpy as np

from jaxgear import welch_psd


def plot_fit(measured, fs, initial, fitted, history, path=None, *, band, nperseg=1024, title=""):
    """Two panels: the PSDs and the loss history. Written to ``path`` if given, else
    returned (a matplotlib Figure, e.g. for a notebook).

    Args:
        measured: measured signal; initial, fitted: simulated signals (leading axes
            are seeds, averaged as spectra) with the starting and fitted parameters.
        history: loss per step [dB^2].
        band: the fit band [Hz] (shaded).
    """
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    for x, label, kw in (
        (measured, "measured", {"color": "k", "lw": 1.2}),
        (initial, "initial model", {"color": "tab:gray", "lw": 0.9, "ls": "--"}),
        (fitted, "fitted model", {"color": "tab:red", "lw": 1.0}),
    ):
        if x is None:
            continue
        x = np.asarray(x)
        f, p = welch_psd(x.reshape(-1, x.shape[-1]), fs, nperseg)
        p = np.asarray(p).reshape(-1, len(f)).mean(axis=0)
        a.semilogx(f[1:], 10 * np.log10(p[1:]), label=label, **kw)
    a.axvspan(*band, color="tab:blue", alpha=0.07, label="fit band")
    a.set_xlabel("frequency [Hz]")
    a.set_ylabel("PSD [dB re 1 (m/s²)²/Hz]")
    a.legend(loc="lower left")
    a.grid(alpha=0.3, which="both")
    a.set_title(title or "measured vs fitted PSD")
    h = np.asarray(history, dtype=float)
    b.semilogy(np.arange(1, len(h) + 1), h, "o-", ms=3)
    b.set_xlabel("step")
    b.set_ylabel("loss [dB²]")
    b.set_title("loss history")
    b.grid(alpha=0.3, which="both")
    fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
