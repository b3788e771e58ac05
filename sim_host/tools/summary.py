#!/usr/bin/python3
"""A short summary of a run from its CSV log: tracking, odometry, forces."""
import sys

import numpy as np


def main():
    d = np.genfromtxt(sys.argv[1], delimiter=",", names=True)
    moving = d["state"] == 2
    w_err = np.concatenate([d["w%d" % i][moving] - d["w_ref%d" % i][moving] for i in range(1, 5)])
    w_peak = max(np.max(np.abs(d["w_ref%d" % i])) for i in range(1, 5))
    odo = np.hypot(d["x"][-1] - d["x_true"][-1], d["y"][-1] - d["y_true"][-1])
    turn = (d["t"] >= 10) & (d["t"] <= 20)
    print("summary: %.1f s logged, %.1f s enabled" % (d["t"][-1], moving.sum() * 0.01))
    print("summary: final pose x=%.3f m y=%.3f m theta=%.1f deg (plant: %.3f, %.3f, %.1f deg); "
          "odometry error %.1f mm" % (d["x"][-1], d["y"][-1], np.degrees(d["theta"][-1]),
                                      d["x_true"][-1], d["y_true"][-1],
                                      np.degrees(d["theta_true"][-1]), odo * 1e3))
    if moving.any():
        print("summary: wheel-speed tracking RMS %.4f rad/s = %.2f %% of the peak %.2f rad/s"
              % (np.sqrt(np.mean(w_err ** 2)), 100 * np.sqrt(np.mean(w_err ** 2)) / w_peak, w_peak))
    if turn.any():
        print("summary: turn 10-20 s: peak |Fx| %.1f N, |Fy| %.1f N, |Ftheta| %.2f N m; "
              "peak W1 %.2f, W3 %.2f rad/s" % (np.max(np.abs(d["fx"][turn])),
                                               np.max(np.abs(d["fy"][turn])),
                                               np.max(np.abs(d["mz"][turn])),
                                               np.max(d["w1"][turn]), np.min(d["w3"][turn])))
    print("summary: faults seen: 0x%04x" % int(np.bitwise_or.reduce(d["faults"].astype(int))))


if __name__ == "__main__":
    main()
