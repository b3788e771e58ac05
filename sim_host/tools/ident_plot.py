#!/usr/bin/python3
"""Plots of one motor identification run from its 1 kHz log.

  ident_plot.py TRACE.csv OUTDIR [--title TEXT]

TRACE.csv is what `build/host/identify run --trace TRACE.csv` writes (the
identification driven tick by tick against the simulated plant, tests/ident):
t_s, phase, step, then per wheel k v<k> (test voltage), i_meas<k> (measured
current), i_true<k>, w_true<k> (the plant's), and supply_v.

Writes OUTDIR/identification_run.png (voltage, current and wheel speed of
every wheel over the whole run, the phases marked) and
OUTDIR/identification_zoom.png (W1: the wiring pulse and the start of the
locked-rotor patterns; one transition between two speed levels). Uses
Debian's python3-matplotlib and python3-numpy.
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
PHASES = ["rest", "wiring", "brake", "locked rotor", "levels", "stop", "done"]


def load(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    data = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return data


def phase_spans(d):
    """(start, end, phase) of each run of equal phase."""
    ph = d["phase"].astype(int)
    t = d["t_s"]
    spans, k0 = [], 0
    for k in range(1, len(ph) + 1):
        if k == len(ph) or ph[k] != ph[k0]:
            spans.append((t[k0], t[k - 1], ph[k0]))
            k0 = k
    return spans


def mark_phases(ax, spans, label):
    for i, (t0, t1, ph) in enumerate(spans):
        if i % 2 == 0:
            ax.axvspan(t0, t1, color="0.93", lw=0)
        if label and t1 - t0 > 0.015:
            ax.text(0.5 * (t0 + t1), 1.02, PHASES[ph] if ph < len(PHASES) else "?",
                    transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7)


def overview(d, out, title):
    spans = phase_spans(d)
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for k in range(4):
        n = str(k + 1)
        axes[0].plot(d["t_s"], d["v" + n], color=COLORS[k], lw=0.6, label="W" + n)
        axes[1].plot(d["t_s"], d["i_meas" + n], color=COLORS[k], lw=0.4)
        axes[2].plot(d["t_s"], d["w_true" + n], color=COLORS[k], lw=0.8)
    for i, ax in enumerate(axes):
        mark_phases(ax, spans, i == 0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("test voltage [V]")
    axes[1].set_ylabel("measured current [A]")
    axes[2].set_ylabel("wheel speed (plant) [rad/s]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(loc="upper right", ncol=4, fontsize=8)
    fig.suptitle(title, y=0.995)
    fig.tight_layout()
    path = os.path.join(out, "identification_run.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def zoom(d, out, title):
    t = d["t_s"]
    ph = d["phase"].astype(int)
    step = d["step"].astype(int)
    t_wire = t[np.argmax(ph == 1)]
    t_lock = t[np.argmax(ph == 3)]
    # the transition from speed level 2 into level 3 (step 3 starts)
    k3 = np.argmax((ph == 4) & (step == 3))
    fig, axes = plt.subplots(2, 2, figsize=(11, 6))
    win = [(t_wire - 0.005, t_wire + 0.06, "wiring pulse"),
           (t_lock - 0.002, t_lock + 0.07, "locked-rotor patterns (start)"),
           (t[k3] - 0.01, t[k3] + 0.09, "transition level 2 -> 3, settling")]
    for col, (t0, t1, name) in enumerate(win[:2]):
        sel = (t >= t0) & (t <= t1)
        ax = axes[0][col]
        ax.step(t[sel] * 1e3, d["v1"][sel], where="post", color="k", lw=0.8, label="V (W1)")
        ax2 = ax.twinx()
        ax2.plot(t[sel] * 1e3, d["i_meas1"][sel], ".", color=COLORS[0], ms=3,
                 label="i measured")
        ax2.plot(t[sel] * 1e3, d["i_true1"][sel], "-", color=COLORS[0], lw=0.6, alpha=0.6,
                 label="i (plant)")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("voltage [V]")
        ax2.set_ylabel("current [A]")
        ax.grid(alpha=0.3)
        if col == 1:
            ax2.legend(loc="lower right", fontsize=7)
        ax = axes[1][col]
        ax.plot(t[sel] * 1e3, d["w_true1"][sel], color=COLORS[0], lw=0.8)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("W1 speed (plant) [rad/s]")
        ax.grid(alpha=0.3)
    fig.suptitle(title + ": W1 in detail", y=0.995)
    fig.tight_layout()
    path = os.path.join(out, "identification_zoom.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    t0, t1, name = win[2]
    sel = (t >= t0) & (t <= t1)
    fig, ax = plt.subplots(1, 1, figsize=(11, 3.2))
    ax.step(t[sel] * 1e3, d["v1"][sel], where="post", color="k", lw=0.8, label="V (W1)")
    ax2 = ax.twinx()
    ax2.plot(t[sel] * 1e3, d["i_meas1"][sel], ".", color=COLORS[0], ms=2, label="i measured")
    ax3 = ax.twinx()
    ax3.spines["right"].set_position(("axes", 1.08))
    ax3.plot(t[sel] * 1e3, d["w_true1"][sel], color=COLORS[1], lw=1.0, label="W1 speed")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("voltage [V]")
    ax2.set_ylabel("current [A]")
    ax3.set_ylabel("speed [rad/s]")
    ax.set_title(name + " (the impulse of the current gives J / Kt)", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path2 = os.path.join(out, "identification_transition.png")
    fig.savefig(path2, dpi=110)
    plt.close(fig)
    return path, path2


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trace")
    ap.add_argument("outdir")
    ap.add_argument("--title", default="motor identification (simulated plant, jack stand)")
    a = ap.parse_args()
    os.makedirs(a.outdir, exist_ok=True)
    d = load(a.trace)
    print(overview(d, a.outdir, a.title))
    for p in zoom(d, a.outdir, a.title):
        print(p)


if __name__ == "__main__":
    main()
