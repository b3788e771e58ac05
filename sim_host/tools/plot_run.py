#!/usr/bin/python3
"""Plots of one simulation run from its CSV log (agv_sim --log).

  plot_run.py RUN.csv OUTDIR [--window T0 T1] [--title TEXT] [--prefix NAME]

Writes OUTDIR/PREFIXpath.png (X-Y path, paper Fig 7), PREFIXwheel_speeds.png
(W1..W4 reference and measured, Fig 8), PREFIXtorques.png (developed torque
in two panels W1/W4 and W2/W3, Fig 9) and PREFIXforces.png (Fx, Fy, Ftheta,
Fig 10). Uses Debian's python3-matplotlib and python3-numpy.
"""
import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]


def load(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def window(d, t0, t1):
    if t0 is None:
        return d
    m = (d["t"] >= t0) & (d["t"] <= t1)
    return d[m]


def save(fig, outdir, name):
    path = os.path.join(outdir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_path(d, w, outdir, prefix, title):
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    ax.plot(d["x_true"], d["y_true"], color="0.6", lw=4, alpha=0.5, label="true path (plant)")
    ax.plot(d["x"], d["y"], color="tab:blue", lw=1.5, label="odometry (firmware)")
    if w is not d:
        ax.plot(w["x"], w["y"], color="tab:red", lw=2.5, label="window %.0f-%.0f s" %
                (w["t"][0], w["t"][-1]))
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    ax.set_title(title + "path X-Y")
    return save(fig, outdir, prefix + "path.png")


def plot_wheels(w, outdir, prefix, title):
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i in range(4):
        ax.plot(w["t"], w["w%d" % (i + 1)], color=COLORS[i], lw=1.6, label="W%d measured" % (i + 1))
        ax.plot(w["t"], w["w_ref%d" % (i + 1)], color=COLORS[i], lw=0.9, ls="--",
                label="W%d reference" % (i + 1))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("wheel speed [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4, fontsize=8, loc="best")
    ax.set_title(title + "wheel speeds (positive: clockwise looking outward)")
    return save(fig, outdir, prefix + "wheel_speeds.png")


def plot_torques(w, outdir, prefix, title):
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    for ax, pair in zip(axes, [(1, 4), (2, 3)]):
        for i in pair:
            ax.plot(w["t"], w["tau%d" % i], color=COLORS[i - 1], lw=1.6, label="tau_d W%d" % i)
        ax.set_ylabel("developed torque [N m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[0].set_title(title + "developed torque (a) W1 and W4, (b) W2 and W3")
    axes[1].set_xlabel("time [s]")
    return save(fig, outdir, prefix + "torques.png")


def plot_forces(w, outdir, prefix, title):
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    for ax, key, true_key, label, unit in [
            (axes[0], "fx", "fx_true", "F_X (longitudinal)", "N"),
            (axes[1], "fy", "fy_true", "F_Y (lateral)", "N"),
            (axes[2], "mz", "mz_true", "F_theta (rotational)", "N m")]:
        ax.plot(w["t"], w[key], color="tab:blue", lw=1.6, label=label + ", estimator")
        ax.plot(w["t"], w[true_key], color="0.5", lw=1.0, ls="--", label="net force on the body (plant)")
        ax.set_ylabel("[%s]" % unit)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title(title + "forces (world frame)")
    axes[2].set_xlabel("time [s]")
    return save(fig, outdir, prefix + "forces.png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("outdir")
    ap.add_argument("--window", nargs=2, type=float, default=None)
    ap.add_argument("--title", default="")
    ap.add_argument("--prefix", default="")
    a = ap.parse_args()
    os.makedirs(a.outdir, exist_ok=True)
    d = load(a.csv)
    w = window(d, *(a.window or (None, None)))
    title = (a.title + ": ") if a.title else ""
    for path in (plot_path(d, w, a.outdir, a.prefix, title), plot_wheels(w, a.outdir, a.prefix, title),
                 plot_torques(w, a.outdir, a.prefix, title), plot_forces(w, a.outdir, a.prefix, title)):
        print(path)


if __name__ == "__main__":
    main()
