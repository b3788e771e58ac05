#!/usr/bin/python3
"""Draws docs/figures/model_conventions.png, the conventions picture of docs/model.md.

  /usr/bin/python3 sim_host/tools/model_figure.py [--out docs/figures/model_conventions.png]

Top view of the vehicle: world/body frames, wheel numbering W1..W4, the wheel
positions (+-a, +-b), the roller axis at the floor contact of each wheel and
the direction each wheel rolls for a positive W_i. The per-wheel signs are
those of agv_kin_geometry_paper() in src/kinematics.c; a and b are the
parameter table's defaults (include/agv/params.h).
"""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

A_HALF = 0.30  # half wheelbase a [m]
B_HALF = 0.25  # half track b [m]

# name, x_sign, y_sign, roller h_i, spin_i (as agv_kin_geometry_paper)
WHEELS = [
    ("W1", -1, +1, +1, +1),
    ("W2", +1, +1, -1, +1),
    ("W3", +1, -1, +1, -1),
    ("W4", -1, -1, -1, -1),
]
CORNER = {(-1, +1): "rear-left", (+1, +1): "front-left", (+1, -1): "front-right",
          (-1, -1): "rear-right"}


def plot(out):
    # Screen coordinates: u = -Y (right), v = X (up): X forward points up, Y left points left.
    def uv(x, y):
        return -y, x

    fig, ax = plt.subplots(figsize=(7.0, 7.6))
    ax.set_aspect("equal")
    ax.axis("off")

    # body
    bx, by = 0.40, 0.35
    corners = [uv(sx * bx, sy * by) for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1), (1, 1))]
    ax.plot([c[0] for c in corners], [c[1] for c in corners], color="0.4", lw=1.2)

    # frame at the centre
    o = uv(0, 0)
    for (dx, dy), lab in (((0.22, 0), "X (forward)"), ((0, 0.22), "Y (left)")):
        e = uv(dx, dy)
        ax.annotate("", xy=e, xytext=o, arrowprops=dict(arrowstyle="-|>", lw=1.6, color="k"))
        ax.text(e[0] + (0.0 if dy == 0 else -0.02), e[1] + (0.025 if dy == 0 else 0.0), lab,
                ha="center" if dy == 0 else "right", va="bottom" if dy == 0 else "center",
                fontsize=10)
    th = np.linspace(np.radians(20), np.radians(110), 40)
    ax.plot(0.09 * np.cos(th) * -1, 0.09 * np.sin(th), color="tab:purple", lw=1.2)
    ax.annotate("", xy=(-0.09 * np.cos(th[0]), 0.09 * np.sin(th[0])),
                xytext=(-0.09 * np.cos(th[2]), 0.09 * np.sin(th[2])),
                arrowprops=dict(arrowstyle="-|>", color="tab:purple", lw=1.2))
    ax.text(-0.13, 0.10, "theta, wz\n(counter-clockwise)", color="tab:purple", fontsize=8,
            ha="center", va="bottom")

    # dimensions a, b
    ax.plot(*zip(uv(0, -0.15), uv(0, -0.19)), color="0.3", lw=0.8)
    ax.annotate("", xy=uv(A_HALF, -0.17), xytext=uv(0, -0.17),
                arrowprops=dict(arrowstyle="<->", color="0.3", shrinkA=0, shrinkB=0,
                                linestyle="--"))
    ax.text(*uv(A_HALF * 0.5, -0.185), "a", ha="left", va="center", fontsize=10, color="0.3")
    ax.annotate("", xy=uv(-A_HALF, -B_HALF), xytext=uv(-A_HALF, 0),
                arrowprops=dict(arrowstyle="<->", color="0.3", shrinkA=0, shrinkB=0,
                                linestyle="--"))
    ax.text(*uv(-A_HALF + 0.015, -B_HALF * 0.5), "b", ha="center", va="bottom", fontsize=10,
            color="0.3")
    ax.text(0.0, -0.50, "a = %.2f m half wheelbase, b = %.2f m half track; lever arm a + b = %.2f m"
            % (A_HALF, B_HALF, A_HALF + B_HALF), ha="center", va="center", fontsize=8.5,
            color="0.3")

    # wheels
    wl, ww = 0.152, 0.06  # drawn length (diameter) and width
    for name, xs, ys, h, spin in WHEELS:
        x, y = xs * A_HALF, ys * B_HALF
        cu, cv = uv(x, y)
        ax.add_patch(plt.Rectangle((cu - ww / 2, cv - wl / 2), ww, wl, fc="0.85", ec="k", lw=1.0))
        # roller axis at the floor contact: direction (1, h) in (x, y)
        d = np.array([1.0, h]) / np.sqrt(2.0) * 0.07
        p0, p1 = uv(x - d[0], y - d[1]), uv(x + d[0], y + d[1])
        ax.plot([p0[0], p1[0]], [p0[1], p1[1]], color="tab:blue", lw=2.2)
        # rolling direction for positive W_i (forward for spin +1)
        s = uv(x, y)
        e = uv(x + spin * 0.12, y)
        off = 0.075 * (1 if ys > 0 else -1)  # beside the wheel, outward
        s = (s[0] - off, s[1])
        e = (e[0] - off, e[1])
        ax.annotate("", xy=e, xytext=s,
                    arrowprops=dict(arrowstyle="-|>", color="tab:red", lw=1.6))
        ha = "right" if ys > 0 else "left"
        lu = cu - 0.105 * (1 if ys > 0 else -1)
        ax.text(lu, cv - 0.075 * xs, "%s %s\nx = %+.2f, y = %+.2f\nh = %+d, spin = %+d"
                % (name, CORNER[(xs, ys)], x, y, h, spin),
                ha=ha, va="center", fontsize=8.5)

    ax.plot([], [], color="tab:blue", lw=2.2, label="roller axis at the floor contact, along (1, h_i)")
    ax.plot([], [], color="tab:red", lw=1.6,
            label="wheel rolls this way for W_i > 0\n(clockwise looking outward)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.08), fontsize=8.5, frameon=False)
    ax.set_xlim(-0.80, 0.80)
    ax.set_ylim(-0.70, 0.50)
    ax.set_title("Top view: frames, wheel numbering (paper Eq 1), spin sign", fontsize=11)
    fig.savefig(out, dpi=110, bbox_inches="tight")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/figures/model_conventions.png")
    plot(ap.parse_args().out)


if __name__ == "__main__":
    main()
