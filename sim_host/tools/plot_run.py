#!/usr/bin/python3
"""Plots of one simulation run from its CSV log (agv_sim --log).

  plot_run.py RUN.csv OUTDIR [--window T0 T1] [--title TEXT] [--prefix NAME]
              [--t-offset S] [--no-truth] [--smooth S]

Writes OUTDIR/PREFIXpath.png (X-Y path, paper Fig 7), PREFIXwheel_speeds.png
(W1..W4 reference and measured, Fig 8), PREFIXtorques.png (developed torque
in two panels W1/W4 and W2/W3, Fig 9) and PREFIXforces.png (Fx, Fy, Ftheta,
Fig 10). Uses Debian's python3-matplotlib and python3-numpy.

--t-offset S  subtracts S from the logged time (e.g. to plot scenario time);
              --window is then in the shifted time.
--no-truth    leaves out the plant's ground truth (for jack-stand runs, whose
              body does not move).
--smooth S    also draws an S-second centred moving average of the torques
              and forces (the raw 10 ms samples stay, thin).

The functions are also used by paper.py (docs/paper-reproduction.md).
"""
import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
LOG_PERIOD_S = 0.01  # sim_log row period


def load(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def window(d, t0, t1, t_offset=0.0):
    if t0 is None:
        return d
    t = d["t"] - t_offset
    m = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return d[m]


def moving_average(y, n):
    """Centred moving average over n samples (n odd); the ends average what
    exists, so the output has the input's length."""
    y = np.asarray(y, dtype=float)
    if n <= 1:
        return y.copy()
    k = np.ones(n)
    return np.convolve(y, k, mode="same") / np.convolve(np.ones_like(y), k, mode="same")


def smooth_samples(smooth_s):
    """Odd sample count of a smooth_s moving average on the 10 ms log."""
    if not smooth_s or smooth_s <= 0:
        return 1
    n = int(round(smooth_s / LOG_PERIOD_S))
    return n + 1 if n % 2 == 0 else n


def save(fig, outdir, name, rect=None):
    path = os.path.join(outdir, name)
    if rect is None:
        fig.tight_layout()
    else:
        fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_path(d, w, outdir, prefix, title, truth=True, cmd_path=None, t_offset=0.0):
    """cmd_path: optional (x, y) arrays of the commanded path over d."""
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    if cmd_path is not None:
        ax.plot(cmd_path[0], cmd_path[1], color="k", lw=1.0, ls=":",
                label="commanded path (integral of q)")
    if truth:
        ax.plot(d["x_true"], d["y_true"], color="0.6", lw=4, alpha=0.5, label="true path (plant)")
    ax.plot(d["x"], d["y"], color="tab:blue", lw=1.5, label="odometry (firmware)")
    if w is not d:
        ax.plot(w["x"], w["y"], color="tab:red", lw=2.5, label="window %.0f-%.0f s" %
                (w["t"][0] - t_offset, w["t"][-1] - t_offset))
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title(title + "path X-Y")
    return save(fig, outdir, prefix + "path.png")


def plot_wheels(w, outdir, prefix, title, t_offset=0.0):
    t = w["t"] - t_offset
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i in range(4):
        ax.plot(t, w["w%d" % (i + 1)], color=COLORS[i], lw=1.6, label="W%d measured" % (i + 1))
        ax.plot(t, w["w_ref%d" % (i + 1)], color=COLORS[i], lw=0.9, ls="--",
                label="W%d reference" % (i + 1))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("wheel speed [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4, fontsize=8, loc="best")
    ax.set_title(title + "wheel speeds (positive: clockwise looking outward)")
    return save(fig, outdir, prefix + "wheel_speeds.png")


def _raw_and_smooth(ax, t, y, ys, color, label, smooth_s):
    if ys is None:
        ax.plot(t, y, color=color, lw=1.6, label=label)
    else:
        ax.plot(t, y, color=color, lw=0.6, alpha=0.35, label=label + ", 10 ms samples")
        ax.plot(t, ys, color=color, lw=2.0, label=label + ", %.1f s mean" % smooth_s)


def plot_torques(w, outdir, prefix, title, t_offset=0.0, smoothed=None, smooth_s=0.0):
    """smoothed: optional dict key -> smoothed array over w (same rows)."""
    t = w["t"] - t_offset
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    for ax, pair in zip(axes, [(1, 4), (2, 3)]):
        for i in pair:
            k = "tau%d" % i
            _raw_and_smooth(ax, t, w[k], None if smoothed is None else smoothed[k],
                            COLORS[i - 1], "tau_d W%d" % i, smooth_s)
        ax.set_ylabel("developed torque [N m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title(title + "developed torque (a) W1 and W4, (b) W2 and W3")
    axes[1].set_xlabel("time [s]")
    return save(fig, outdir, prefix + "torques.png")


def plot_forces(w, outdir, prefix, title, truth=True, t_offset=0.0, smoothed=None,
                smooth_s=0.0, extra=None):
    """extra: optional list of (key -> array over w, label, style dict) lines
    drawn in every panel that has the key (e.g. M a from the plant)."""
    t = w["t"] - t_offset
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.4), sharex=True)
    for ax, key, true_key, label, unit in [
            (axes[0], "fx", "fx_true", "F_X (longitudinal)", "N"),
            (axes[1], "fy", "fy_true", "F_Y (lateral)", "N"),
            (axes[2], "mz", "mz_true", "F_theta (rotational)", "N m")]:
        _raw_and_smooth(ax, t, w[key], None if smoothed is None else smoothed[key],
                        "tab:blue", label + ", estimator", smooth_s)
        if truth and extra is None:
            ax.plot(t, w[true_key], color="0.5", lw=1.0, ls="--",
                    label="net force on the body (plant)")
        for series, lab, style in (extra or []):
            if key in series:
                ax.plot(t, series[key], label=lab, **style)
        ax.set_ylabel("%s [%s]" % (label.split()[0], unit))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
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
    ap.add_argument("--t-offset", type=float, default=0.0)
    ap.add_argument("--no-truth", action="store_true")
    ap.add_argument("--smooth", type=float, default=0.0)
    a = ap.parse_args()
    os.makedirs(a.outdir, exist_ok=True)
    d = load(a.csv)
    w = window(d, *(a.window or (None, None)), t_offset=a.t_offset)
    title = (a.title + ": ") if a.title else ""
    smoothed = None
    n = smooth_samples(a.smooth)
    if n > 1:
        keep = np.isin(d["t"], w["t"])
        smoothed = {k: moving_average(d[k], n)[keep]
                    for k in ["tau1", "tau2", "tau3", "tau4", "fx", "fy", "mz"]}
    truth = not a.no_truth
    for path in (plot_path(d, w, a.outdir, a.prefix, title, truth=truth, t_offset=a.t_offset),
                 plot_wheels(w, a.outdir, a.prefix, title, t_offset=a.t_offset),
                 plot_torques(w, a.outdir, a.prefix, title, t_offset=a.t_offset,
                              smoothed=smoothed, smooth_s=a.smooth),
                 plot_forces(w, a.outdir, a.prefix, title, truth=truth, t_offset=a.t_offset,
                             smoothed=smoothed, smooth_s=a.smooth)):
        print(path)


if __name__ == "__main__":
    main()
