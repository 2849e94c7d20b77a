"""Write tests/data/regression.npz: today's end points, to hold later refactors to them.

Run once on the commit named in the file (``python tests/data/make_regression.py``). It
records, for every scenario under every coupling, fixed-step RK4 at 1 ms sampled every
0.1 s, and for every run of ``coopreach reproduce`` the default adaptive run (DOP853,
rtol 1e-10, atol 1e-12) sampled every 0.1 s. ``tests/test_regression.py`` reruns them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from coopreach import scenarios
from coopreach.studies.report import EXPERIMENTS

HERE = Path(__file__).resolve().parent
COUPLINGS = ("none", "joint", "mirror", "velocity", "output")
DT_OUT = 0.1
"""Sampling of the recorded end points [s]: 10 samples a second keep the file small."""


def robot_experiments() -> list[tuple[str, tuple[str, ...]]]:
    out = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        if name not in {e.scenario for e in EXPERIMENTS}:
            out.append((name, ("none", sc.default_coupling)))
    return out


def main() -> None:
    arrays: dict[str, np.ndarray] = {}
    for name in scenarios.names():
        sc = scenarios.get(name)
        for label in COUPLINGS:
            traj = sc.simulate(label, method="rk4", dt=1e-3, dt_out=DT_OUT)
            arrays[f"rk4/{name}/{label}/x"] = np.hstack([traj.x_left, traj.x_right])
            print("rk4", name, label, traj.t[-1], flush=True)
    runs = [(e.scenario, e.couplings) for e in EXPERIMENTS] + robot_experiments()
    for name, labels in runs:
        sc = scenarios.get(name)
        for label in labels:
            traj = sc.simulate(label, dt_out=DT_OUT)
            arrays[f"adaptive/{name}/{label}/x"] = np.hstack([traj.x_left, traj.x_right])
            print("adaptive", name, label, traj.t[-1], flush=True)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=HERE, check=True).stdout.strip()
    arrays["commit"] = np.array(commit)
    np.savez_compressed(HERE / "regression.npz", **arrays)


if __name__ == "__main__":
    sys.exit(main())
