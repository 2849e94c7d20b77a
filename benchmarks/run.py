"""coopreach benchmarks: per-step cost of each simulation path against a straightforward loop.

Workloads (10 s simulated at 1 ms steps):
  W1  the two planar 2-link arms of seed 000 (SPEC §4), mirror spring coupling;
  W2  two 7-DOF Panda arms under gravity with gravity compensation (scenario panda-pair).
  W-carry, W-carry-3D  both hands holding one object (scenarios planar2-shoulders-carry,
      panda-pair-carry): the closed chain's RK4 step against the free pair's, same arms,
      same controller, same dt (1 s simulated: the cooperative terms run in Python).
  W1-delay  the W1 pair with 20 ms delays each way (issues 13, 17): the delayed spring and
      damper against their undelayed couplings, and the wave channel (compiled and Python,
      RK4 and Euler) against the undelayed mirror spring.
  W1-energy  the W1 pair with its coupling written as an energy term (issue 27: a hardening
      spring with k3 = 0, i.e. the built-in spring's law) on the compiled engine and on the
      Python path, against the built-in coupling spring of the same stiffness on the engine
      (DOP853, warm: the generated C compiled and loaded before timing; goal ≤ 1.5x).
  W1-sampled, W2-sampled  a digital controller at 1 kHz (coopreach.sampled) on the compiled
      engine against the continuous compiled run of the same scenario, per simulated
      second (``us/step`` per 0.1 ms simulated: the sampled run's RK4 inner step).

  W1-camera, W2-camera  camera-in-the-loop runs (coopreach.camera, issue 15): the planar
      pair seen by the top camera, the Panda pair by the stereo pair, continuous with an
      ideal camera and sampled at 1 kHz with camera frames (100 Hz, 20 ms latency, 0.5 px
      noise), against the same scenario without a camera, per simulated second (``us/step``
      per 1 ms simulated). Camera runs go on the Python path, and compiled where the engine
      has the image terms (else that option is skipped, saying why); each record carries
      its ``backend`` and ``python_only_terms``.

The C++ floor (W1, W2): per step, 1 (Euler) or 4 (RK4) times Pinocchio's joint Jacobians,
both end frames' placements and LOCAL_WORLD_ALIGNED Jacobians and ABA, timed in C++ on the
engine's own model with no controller arithmetic (``FastLoop.floor_us``); its record carries
``compiled_over_floor``, the compiled fixed-step run's cost over it (issue 17: at most 2).
The engine itself computes less than the floor: its right-hand side runs ABA's passes one
by one and assembles the torque from the first pass's kinematics, so it does not compute
the joint Jacobians a second time (a ratio below 1 is possible). The batch records
(W1-batch, and W2-batch: 32 Panda pairs in one compiled batch on 1 thread, Euler and RK4)
carry ``compiled_over_floor`` too, as CPU time per scenario step (wall time × threads)
over the floor.

Baseline ("straightforward"): a plain Python loop over Pinocchio, per arm and step
forwardKinematics, updateFramePlacement, computeFrameJacobian, (computeGeneralizedGravity,)
aba and numpy glue, semi-implicit Euler or RK4 with the controller evaluated at every stage.
Every option runs in this same process, interleaved with the baseline, repeated, and the
median is reported with its ratio to the baseline of the same workload and integrator.

W1-dynamics, W2-dynamics  (issue 28) a 60 s DOP853 run of seed 000 and of the Panda pair
  with the engine's generated dynamics (coopreach.codegen, the default) against the same run
  with dynamics="pinocchio" (native Pinocchio), interleaved; goals ≤ 0.30x and ≤ 0.45x, the
  end points equal to 1e-9 m. Every record carries ``dynamics``: the engine's dynamics it
  ran on (the default's, "generated" where a C compiler is present, unless the record says).

W1-lanes, W2-lanes  (issue 28) a batch of 256 10 s DOP853 runs of seed 000 and of the Panda
  pair (λ drawn in [0.25, 1], q0 perturbed), in SIMD lanes (coopreach.codegen.lanes) against
  one run per call, interleaved: the engine's batch call (CPU time) and simulate_batch (wall
  time); goal per-run time <= 0.5x; records carry ``lanes`` and ``dynamics``.

Usage: python benchmarks/run.py [--json PATH] [--repeats N] [--quick] [--skip-sweep]
                                [--only sampled|camera|sweep|delay|energy|dynamics|lanes]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from coopreach import scenarios  # noqa: E402
from coopreach.codegen import current_dynamics, use_dynamics  # noqa: E402
from coopreach.sim import (  # noqa: E402
    BLOWUP_LIMIT,
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    available,
    compile_loop,
    simulate_batch,
)
from coopreach.sim.common import output_times  # noqa: E402
from coopreach.sim.compiled import run_many_adaptive  # noqa: E402

DT = 1e-3
T_SIM = 10.0
LWA = pin.LOCAL_WORLD_ALIGNED


# --------------------------------------------------------------------------------------
# The straightforward loop (baseline)
# --------------------------------------------------------------------------------------
class Straightforward:
    """Reaching law + mirror spring, one Pinocchio model per arm, numpy glue."""

    def __init__(self, sc: Any) -> None:
        system = sc.system
        loop = sc.closed_loop("mirror")
        self.arms = [(a.model, a.model.createData(), a.ee_frame_id) for a in
                     (system.left, system.right)]
        self.k = system.task_dim
        self.Kp = [law.Kp for law in loop.laws]
        self.Kd = [law.Kd for law in loop.laws]
        self.x_d = loop.laws[0].x_d
        self.Kc = loop.coupling.K_c
        self.S = loop.coupling.sign_map
        self.gravity = not system.planar
        self.q0 = list(system.split(sc.q0(), "q"))

    def accelerations(self, qs: list, vs: list) -> list:
        e = qs[0] - self.S * qs[1]
        cpl = [-(self.Kc @ e), self.S * (self.Kc @ e)]
        out = []
        for i, (m, d, f) in enumerate(self.arms):
            pin.forwardKinematics(m, d, qs[i])
            x = pin.updateFramePlacement(m, d, f).translation[: self.k]
            J = pin.computeFrameJacobian(m, d, qs[i], f, LWA)[: self.k]
            tau = -(self.Kd[i] @ vs[i]) - J.T @ (self.Kp[i] @ (x - self.x_d)) + cpl[i]
            if self.gravity:
                tau = tau + pin.computeGeneralizedGravity(m, d, qs[i])
            out.append(pin.aba(m, d, qs[i], vs[i], tau))
        return out

    def run(self, steps: int, method: str) -> list:
        qs = [q.copy() for q in self.q0]
        vs = [np.zeros_like(q) for q in qs]
        ms = [a[0] for a in self.arms]
        h = DT
        for _ in range(steps):
            if method == "euler":
                acc = self.accelerations(qs, vs)
                vs = [v + h * a for v, a in zip(vs, acc, strict=True)]
                qs = [pin.integrate(m, q, h * v) for m, q, v in zip(ms, qs, vs, strict=True)]
            else:
                a1 = self.accelerations(qs, vs)
                q2 = [pin.integrate(m, q, 0.5 * h * v) for m, q, v in zip(ms, qs, vs, strict=True)]
                v2 = [v + 0.5 * h * a for v, a in zip(vs, a1, strict=True)]
                a2 = self.accelerations(q2, v2)
                q3 = [pin.integrate(m, q, 0.5 * h * v) for m, q, v in zip(ms, qs, v2, strict=True)]
                v3 = [v + 0.5 * h * a for v, a in zip(vs, a2, strict=True)]
                a3 = self.accelerations(q3, v3)
                q4 = [pin.integrate(m, q, h * v) for m, q, v in zip(ms, qs, v3, strict=True)]
                v4 = [v + h * a for v, a in zip(vs, a3, strict=True)]
                a4 = self.accelerations(q4, v4)
                qs = [pin.integrate(m, q, h / 6 * (va + 2 * vb + 2 * vc + vd))
                      for m, q, va, vb, vc, vd in zip(ms, qs, vs, v2, v3, v4, strict=True)]
                vs = [v + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                      for v, b1, b2, b3, b4 in zip(vs, a1, a2, a3, a4, strict=True)]
        return qs


# --------------------------------------------------------------------------------------
# MuJoCo with the same controller in Python (W1 only: the planar arms as MJCF)
# --------------------------------------------------------------------------------------
def mujoco_w1(sc: Any) -> Callable[[int], Any] | None:
    try:
        import mujoco
    except ImportError:
        return None
    from coopreach.model.planar import PLANAR_ARMS

    p = PLANAR_ARMS["planar_2link_a"]

    def chain(side: str) -> str:
        xml, close = "", ""
        for i, (L, m, I) in enumerate(zip(p.lengths, p.masses, p.inertias, strict=True)):
            pos = "0 0 0" if i == 0 else f"{p.lengths[i - 1]} 0 0"
            xml += (f'<body name="{side}{i}" pos="{pos}"><joint name="{side}j{i}" type="hinge" '
                    f'axis="0 0 1" damping="0"/><inertial pos="{L / 2} 0 0" mass="{m}" '
                    f'diaginertia="{0.01 * I} {I} {I}"/>')
            close += "</body>"
        xml += f'<site name="{side}ee" pos="{p.lengths[-1]} 0 0"/>'
        return xml + close

    mjcf = (f'<mujoco><option timestep="{DT}" integrator="Euler" gravity="0 0 -9.81"/>'
            f'<worldbody>{chain("L")}{chain("R")}</worldbody></mujoco>')
    model = mujoco.MjModel.from_xml_string(mjcf)
    data = mujoco.MjData(model)
    loop = sc.closed_loop("mirror")
    Kp, Kd, x_d = loop.laws[0].Kp, loop.laws[0].Kd, loop.laws[0].x_d
    Kc, S = loop.coupling.K_c, loop.coupling.sign_map
    sites = [model.site("Lee").id, model.site("Ree").id]
    jacp = np.zeros((3, model.nv))
    q0 = sc.q0()

    def run(steps: int) -> Any:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q0
        mujoco.mj_forward(model, data)
        for _ in range(steps):
            q, v = data.qpos, data.qvel
            e = q[:2] - S * q[2:]
            tau = np.empty(4)
            for i, sl in enumerate((slice(0, 2), slice(2, 4))):
                mujoco.mj_jacSite(model, data, jacp, None, sites[i])
                x = data.site_xpos[sites[i]][:2]
                tau[sl] = -(Kd @ v[sl]) - jacp[:2, sl].T @ (Kp @ (x - x_d))
            tau[:2] -= Kc @ e
            tau[2:] += S * (Kc @ e)
            data.qfrc_applied[:] = tau
            mujoco.mj_step(model, data)
        return data.qpos.copy()

    return run


# --------------------------------------------------------------------------------------
# Measurement
# --------------------------------------------------------------------------------------
def peak_memory(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Peak memory traced by tracemalloc during one (untimed) call [MiB], and its result.

    tracemalloc slows every allocation, so timings come from separate, untraced calls.
    numpy arrays, including those the compiled loop returns, are traced.
    """
    tracemalloc.start()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return peak, out


def interleaved(options: dict[str, Callable[[], Any]], repeats: int,
                memory: dict[str, Callable[[], Any]] | None = None) -> dict[str, tuple]:
    """Run every option ``repeats`` times round-robin; median wall time and peak memory.

    ``memory`` may give a shorter stand-in run for an option's memory measurement: the
    straightforward loops store nothing, so their peak does not grow with the duration, and
    tracemalloc slows their per-step allocations about fivefold.
    """
    times: dict[str, list[float]] = {k: [] for k in options}
    for _ in range(repeats):
        for name, fn in options.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    memory = memory or {}
    return {k: (statistics.median(times[k]), peak_memory(memory.get(k, fn))[0])
            for k, fn in options.items()}


CARRY_T_SIM = 1.0
"""Simulated time of the carrying workloads [s]: their Python paths take ~0.4-0.9 ms per RK4
step, so 1 s (1000 steps) already times the step to a few percent ("closed chain compiled",
~15-50 us a step, is timed over the same 1000 steps)."""


class CarrySteps:
    """RK4 steps of two arms under a carrying scenario's controller, free or holding the object.

    Both paths evaluate the same cooperative controller (every term's torque and dissipation
    rate, as :func:`coopreach.sim.simulate_carry` does) and step with the same
    :func:`~coopreach.sim.integrators.rk4_step` at the same dt; they differ only in the
    dynamics: Pinocchio's ABA on the arms alone, or its constraint dynamics on arms + object.
    """

    def __init__(self, name: str) -> None:
        self.sc = scenarios.get(name)
        self.chain, self.q0 = self.sc.chain_and_start
        self.loop = self.sc.closed_loop()
        self.model = self.sc.system.model
        self.data = self.model.createData()
        self.dissipative = [t for t in self.loop.terms if hasattr(t, "dissipation")]
        self._rate = 0.0

    def _torque(self, t: float, q: Any, v: Any) -> Any:
        na, nv = self.chain.nq_arms, self.chain.nv_arms
        s = self.loop.state(t, q[:na], v[:nv])
        tau = np.zeros(nv)
        for term in self.loop.terms:
            term.add_torque(s, tau)
        self._rate = float(sum(term.dissipation(s) for term in self.dissipative))
        return tau

    def run(self, steps: int, closed: bool) -> Any:
        from coopreach.sim.integrators import rk4_step

        if closed:
            q, v = self.q0.copy(), np.zeros(self.chain.nv)
            def f(t: float, q: Any, v: Any) -> Any:  # noqa: E306
                return self.chain.acceleration(q, v, self._torque(t, q, v))
            integrate = self.chain.integrate
        else:
            q, v = self.q0[: self.chain.nq_arms].copy(), np.zeros(self.chain.nv_arms)
            def f(t: float, q: Any, v: Any) -> Any:  # noqa: E306
                return pin.aba(self.model, self.data, q, v, self._torque(t, q, v))
            def integrate(q: Any, dq: Any) -> Any:  # noqa: E306
                return pin.integrate(self.model, q, dq)
        D = 0.0
        for i in range(steps):
            q, v, D = rk4_step(f, lambda *_: self._rate, integrate, i * DT, q, v, D, DT)
        return q


def bench_carry(t_sim: float, repeats: int) -> list[tuple[str, str, str, float, int, float,
                                                          float]]:
    """The carrying workloads: (workload, option, integrator, run [s], steps, peak MiB,
    baseline us/step) per option; the baseline is the free pair."""
    steps = int(round(t_sim / DT))
    out = []
    for workload, name in (("W-carry", "planar2-shoulders-carry"),
                           ("W-carry-3D", "panda-pair-carry")):
        cs = CarrySteps(name)
        res = interleaved({
            "free pair, same controller (baseline)": lambda cs=cs: cs.run(steps, False),
            "closed chain (constraint dynamics)": lambda cs=cs: cs.run(steps, True),
            "closed chain, simulate_carry (10 ms out)": lambda cs=cs: cs.sc.simulate(
                t_final=t_sim, backend="python"),
            # issue 17: the same run on the engine (coopreach/_native/carry.cpp), audit included
            "closed chain compiled": lambda cs=cs: cs.sc.simulate(t_final=t_sim,
                                                                  backend="compiled"),
        }, repeats, memory={
            "free pair, same controller (baseline)": lambda cs=cs: cs.run(steps // 10, False),
            "closed chain (constraint dynamics)": lambda cs=cs: cs.run(steps // 10, True)})
        b = res["free pair, same controller (baseline)"][0] / steps * 1e6
        out += [(workload, opt, "rk4", el, steps, peak, b) for opt, (el, peak) in res.items()]
    return out


SAMPLED_RATE_HZ = 1000.0
SAMPLED_INNER = 1e-4
"""The sampled run's inner RK4 step [s] (coopreach.sampled.INNER_STEP: 10 a period at
1 kHz); the records count per step of it, so ``us/step`` x 1e4 is the cost per simulated
second, and the ratios are per simulated second."""
SAMPLED_PYTHON_T_SIM = 1.0
"""Simulated time of the Python sampled path [s] (~40 us per RK4 stage: 1 s is 40 000)."""


def bench_sampled(t_sim: float, repeats: int) -> list[tuple[str, str, str, float, int, float,
                                                            float]]:
    """The 1 kHz sampled runs (issue 14/17): per workload, against the continuous compiled
    RK4 run at the same step (baseline), the 1 ms steps of both, the continuous default
    (DOP853) and the Python sampled path; (workload, option, integrator, run [s], inner
    steps of 0.1 ms simulated, peak MiB, baseline us/step)."""
    from dataclasses import replace

    out = []
    t_py = min(t_sim, SAMPLED_PYTHON_T_SIM)
    n, n_py = int(round(t_sim / SAMPLED_INNER)), int(round(t_py / SAMPLED_INNER))
    for workload, name in (("W1-sampled", "planar2-shared-base"),
                           ("W2-sampled", "panda-pair")):
        sc = scenarios.get(name)
        sd = replace(sc, rate_hz=SAMPLED_RATE_HZ)
        opts = {
            "continuous rk4 0.1 ms (baseline)": lambda sc=sc: sc.simulate(
                "mirror", t_final=t_sim, method="rk4", dt=SAMPLED_INNER, backend="compiled"),
            "sampled 1 kHz, compiled, 0.1 ms": lambda sd=sd: sd.simulate(
                "mirror", t_final=t_sim, backend="compiled"),
            "continuous rk4 1 ms": lambda sc=sc: sc.simulate(
                "mirror", t_final=t_sim, method="rk4", dt=DT, backend="compiled"),
            "sampled 1 kHz, compiled, 1 ms": lambda sd=sd: sd.simulate(
                "mirror", t_final=t_sim, dt=DT, backend="compiled"),
            "continuous default (DOP853)": lambda sc=sc: sc.simulate(
                "mirror", t_final=t_sim, backend="compiled"),
        }
        res = interleaved(opts, repeats)
        b = res["continuous rk4 0.1 ms (baseline)"][0] / n * 1e6
        out += [(workload, opt, "DOP853" if "DOP853" in opt else "rk4", el, n, peak, b)
                for opt, (el, peak) in res.items()]
        py = interleaved({"sampled 1 kHz, python, 0.1 ms": lambda sd=sd: sd.simulate(
            "mirror", t_final=t_py, backend="python")}, 1)
        out += [(workload, opt, "rk4", el, n_py, peak, b) for opt, (el, peak) in py.items()]
    return out


CAMERA_T_SIM = 1.0
"""Simulated time of the camera workloads [s]: their image terms run in Python (the sampled
camera run ~3-7 s per simulated second), so 1 s (1000 controller periods) times them."""
CAMERA_FRAMES = dict(camera_rate_hz=100.0, camera_latency_s=0.02, pixel_noise_px=0.5)
"""The sampled camera: 100 frames per second, each 20 ms old on arrival, 0.5 px noise."""


def bench_camera(t_sim: float, repeats: int) -> list[tuple[str, str, str, float, int, float,
                                                           float, dict[str, Any]]]:
    """Camera in the loop (issue 15): per workload, against the same scenario without a
    camera on the compiled engine (baseline), continuous RK4 at 1 ms and sampled at 1 kHz,
    camera runs on the Python path and, where the engine takes the image terms, compiled;
    (workload, option, integrator, run [s], ms simulated, peak MiB, baseline us per ms
    simulated, {backend, python_only_terms}): the ratios are per simulated second."""
    from dataclasses import replace

    from coopreach.exceptions import OptionError

    out = []
    n = int(round(t_sim / DT))
    rk4 = dict(method="rk4", dt=DT)  # the continuous runs' fixed step
    for workload, name, camera in (("W1-camera", "planar2-shared-base", "top"),
                                   ("W2-camera", "panda-pair", "stereo")):
        sc = scenarios.get(name)
        cam = replace(sc, camera=camera)
        sd = replace(sc, rate_hz=SAMPLED_RATE_HZ)
        sd_cam = replace(sd, camera=camera, **CAMERA_FRAMES)
        frames = f"sampled 1 kHz, {camera} 100 Hz frames"
        opts = {
            "no camera, compiled rk4 1 ms (baseline)": lambda sc=sc: sc.simulate(
                "mirror", t_final=t_sim, backend="compiled", **rk4),
            "no camera, python rk4 1 ms": lambda sc=sc: sc.simulate(
                "mirror", t_final=t_sim, backend="python", **rk4),
            f"ideal {camera} camera, python rk4 1 ms": lambda cam=cam: cam.simulate(
                "mirror", t_final=t_sim, backend="python", **rk4),
            f"ideal {camera} camera, compiled rk4 1 ms": lambda cam=cam: cam.simulate(
                "mirror", t_final=t_sim, backend="compiled", **rk4),
            "sampled 1 kHz, no camera, compiled": lambda sd=sd: sd.simulate(
                "mirror", t_final=t_sim, backend="compiled"),
            "sampled 1 kHz, no camera, python": lambda sd=sd: sd.simulate(
                "mirror", t_final=t_sim, backend="python"),
            f"{frames}, python": lambda sd_cam=sd_cam: sd_cam.simulate(
                "mirror", t_final=t_sim, backend="python"),
            f"{frames}, compiled": lambda sd_cam=sd_cam: sd_cam.simulate(
                "mirror", t_final=t_sim, backend="compiled"),
        }
        info = {}
        for opt, fn in list(opts.items()):  # one untimed run each: warms it, gives its info
            try:
                info[opt] = fn().info
            except OptionError as exc:  # the engine has no form of the image terms
                print(f"  {workload:9s} {opt}: not run ({str(exc).split(';')[0]})")
                del opts[opt]
        res = interleaved(opts, repeats)
        b = res["no camera, compiled rk4 1 ms (baseline)"][0] / n * 1e6
        out += [(workload, opt, "rk4", el, n, peak, b,
                 dict(backend=info[opt].get("backend"),
                      python_only_terms=info[opt].get("python_only_terms", [])))
                for opt, (el, peak) in res.items()]
    return out


FLOOR_REPS = 20000
"""Right-hand sides the C++ floor is timed over (~25-100 ms)."""


def bench_energy(t_sim: float, repeats: int) -> list[tuple[str, str, str, float, int, float,
                                                             float]]:
    """W1-energy: the coupling spring as an energy term, compiled and Python, against the
    built-in spring on the engine (DOP853, same gains); ``us/step`` per 1 ms simulated."""
    from dataclasses import dataclass

    from coopreach import simulate, sym
    from coopreach.terms import CouplingSpring, EnergyTerm

    @dataclass(frozen=True)
    class HardeningSpring(EnergyTerm):
        k1: float = 20.0
        k3: float = 0.0

        def potential(self, a: Any) -> Any:
            e = a.q_left + a.q_right  # S = −I, the W1 pair's mirror map
            r2 = sym.dot(e, e)
            return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2**2

    sc = scenarios.get("planar2-shared-base")
    n = sc.system.left.nv
    S, K = -np.ones(n), 20.0 * np.eye(n)
    base = sc.closed_loop("none")
    energy, spring = base.with_terms(HardeningSpring()), base.with_terms(CouplingSpring(S, K, K))
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    names = ("built-in spring (baseline)", "energy spring, compiled", "energy spring, python")
    opts = {names[0]: lambda: simulate(spring, q0, v0, t_sim, backend="compiled"),
            names[1]: lambda: simulate(energy, q0, v0, t_sim, backend="compiled"),
            names[2]: lambda: simulate(energy, q0, v0, t_sim, backend="python")}
    for fn in opts.values():
        fn()  # warm: built, compiled and loaded
    res = interleaved(opts, repeats)
    steps = int(round(t_sim / DT))
    b = res[names[0]][0] / steps * 1e6
    return [("W1-energy", opt, "DOP853", el, steps, peak, b) for opt, (el, peak) in res.items()]


def cxx_floor(sc: Any, stages: int) -> float | None:
    """µs per step of the C++ floor: ``stages`` × (Pinocchio's joint Jacobians, both end
    frames' placements and LOCAL_WORLD_ALIGNED Jacobians, ABA), timed in C++; ``None``
    without the engine. The median of 3 timings."""
    from coopreach.sim import available, compile_loop
    if not available():
        return None
    fast = compile_loop(sc.closed_loop())
    q = sc.q0()
    v = np.full(len(q), 0.1)
    return stages * float(np.median([fast.floor_us(q, v, np.zeros(len(q)), FLOOR_REPS)
                                     for _ in range(3)]))


W2_BATCH = 32
"""Scenarios in the W2 batch (the Panda pair, λ drawn in [0.25, 1])."""


def w2_batch(t_sim: float, repeats: int, record: Callable[..., None],
             records: list[dict[str, Any]],
             over_floor: Callable[[dict[str, Any], float | None, int], None]) -> None:
    """W2-batch: ``W2_BATCH`` Panda pairs in one compiled batch (1 thread), Euler and RK4,
    each per scenario step against the single compiled run's baseline and the C++ floor."""
    from coopreach.sim import simulate_batch
    rng = np.random.default_rng(1)
    n = 8 if t_sim < T_SIM else W2_BATCH
    loops, q0s = [], []
    for _ in range(n):
        s = scenarios.get("panda-pair", lam=float(rng.uniform(0.25, 1.0)))
        loops.append(s.closed_loop("mirror"))
        q0s.append(s.q0())
    v0s = [np.zeros(len(q0s[0]))] * n
    steps = int(round(t_sim / DT))
    for integ in ("euler", "rk4"):
        res = interleaved({f"batch of {n}, 1 thread": lambda integ=integ: simulate_batch(
            loops, q0s, v0s, t_sim, method=integ, dt=DT, threads=1)}, repeats)
        single = next(r for r in records if r["workload"] == "W2" and r["integrator"] == integ
                      and r["option"] == "coopreach compiled (default)")
        floor = next((r["us_per_step"] for r in records if r["workload"] == "W2"
                      and r["integrator"] == integ and r["option"].startswith("C++ floor")),
                     None)
        for opt, (el, peak) in res.items():
            record("W2-batch", opt + " (per scenario)", integ, el, steps * n, peak,
                   single["us_per_step"])
            over_floor(records[-1], floor, 1)


LANES_BATCH = 256
"""Runs in each lanes batch (issue 28: per-run time of a 256-run batch)."""
LANES_FIXED_BATCH = 32
"""Runs in each fixed-step lanes batch (as W2-batch's)."""


def bench_lanes(t_sim: float, n: int, repeats: int) -> list[dict[str, Any]]:
    """Batches of ``n`` ``t_sim``-second DOP853 runs of one model, in SIMD lanes against one
    run per call (issue 28: per-run time <= 0.5x), for the seed 000 pair and the Panda pair.

    Also the first ``LANES_FIXED_BATCH`` runs with RK4 and Euler at 1 ms (``run_many_lanes``
    against ``run_many``, engine CPU per step). Two levels, each interleaved and the same
    runs: the engine's batch call alone
    (``run_many_adaptive_lanes`` against ``run_many_adaptive``, 1 thread, this process's CPU
    time: the steadier on a shared machine) and :func:`simulate_batch` (1 thread, wall time,
    with each run's Python assembly, what a sweep chunk calls), lanes on and off
    (:func:`coopreach.codegen.lanes.use_lanes`). The lanes' results must equal one run per
    call exactly; the record says whether they did.
    """
    from coopreach.codegen import lanes
    from coopreach.sim.common import last_interval
    from coopreach.sim.compiled import lane_groups, run_many_adaptive_lanes, run_many_lanes

    out: list[dict[str, Any]] = []
    for workload, name in (("W1-lanes", "planar2-shared-base"), ("W2-lanes", "panda-pair")):
        rng = np.random.default_rng(28)
        loops, q0s = [], []
        for _ in range(n):
            s = scenarios.get(name, lam=float(rng.uniform(0.25, 1.0)))
            loops.append(s.closed_loop())
            q0s.append(s.q0() + rng.normal(0.0, 0.02, s.system.nq))
        v0s = [np.zeros(len(q0s[0]))] * n
        fasts = [compile_loop(loop) for loop in loops]
        groups, rest = lane_groups(fasts)  # builds (or loads) the lane library: not timed
        if not groups:
            print(f"  {workload}: no lanes here (engine {'built' if available() else 'absent'}"
                  f", {len(rest)} runs one per call)")
            continue
        lib = groups[0][0]
        t_out = output_times(t_sim, 0.01)
        args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, [10**9] * n,
                [math.inf] * n, 1)
        runs: dict[str, Any] = {}
        cpu: dict[str, list[float]] = {"one run per call": [], "lanes": []}
        wall: dict[str, list[float]] = {"one run per call": [], "lanes": []}
        for _ in range(repeats):
            for opt in cpu:
                c0, w0 = time.process_time(), time.perf_counter()
                with lanes.use_lanes(opt == "lanes"):
                    runs[opt] = run_many_adaptive_lanes(fasts, q0s, v0s, *args)
                wall[opt].append(time.perf_counter() - w0)
                cpu[opt].append(time.process_time() - c0)
        same = all(np.array_equal(a.Q, b.Q) and np.array_equal(a.V, b.V)
                   and a.evaluations == b.evaluations and a.status == b.status
                   for a, b in zip(runs["lanes"], runs["one run per call"], strict=True))
        n_eval = sum(r.evaluations for r in runs["one run per call"])
        base = statistics.median(cpu["one run per call"])
        for opt in cpu:
            c = statistics.median(cpu[opt])
            out.append(dict(workload=workload, option=f"engine batch of {n}, {opt}",
                            integrator="DOP853", us_per_step=c / n_eval * 1e6,
                            whole_run_s=statistics.median(wall[opt]), peak_mib=0.0,
                            ratio_to_baseline=c / base, dynamics=current_dynamics(),
                            lanes=opt == "lanes", per_run_ms=c / n * 1e3, cpu_s=c,
                            width=lib.width, simd=lib.simd, equal_bitwise=same))
        print(f"{workload} {name}: {n} runs of {t_sim:g} s, engine CPU per run: one run per "
              f"call {base / n * 1e3:.3f} ms, lanes {out[-1]['per_run_ms']:.3f} ms "
              f"({lib.width} lanes, {'AVX2' if lib.simd else 'portable'}): ratio "
              f"{out[-1]['ratio_to_baseline']:.3f} (goal <= 0.50: "
              f"{'met' if out[-1]['ratio_to_baseline'] <= 0.5 else 'NOT met'}); "
              f"{n_eval / n:.0f} evaluations per run; results equal bit for bit: {same}")
        # fixed-step batches (run_many's, W*-batch's integrators): engine CPU per step
        n_fixed = min(n, LANES_FIXED_BATCH)
        every = int(round(0.01 / DT))
        last_steps, last_dt = last_interval(t_out, every, DT)
        for integ in ("euler", "rk4"):
            fargs = (DT, every, len(t_out), last_dt, last_steps, integ == "rk4", BLOWUP_LIMIT, 1)
            fcpu: dict[str, list[float]] = {"one run per call": [], "lanes": []}
            fruns: dict[str, Any] = {}
            for _ in range(repeats):
                for opt in fcpu:
                    c0 = time.process_time()
                    with lanes.use_lanes(opt == "lanes"):
                        fruns[opt] = run_many_lanes(fasts[:n_fixed], q0s[:n_fixed],
                                                    v0s[:n_fixed], *fargs)
                    fcpu[opt].append(time.process_time() - c0)
            fsame = all(np.array_equal(a.Q, b.Q) and np.array_equal(a.D, b.D)
                        for a, b in zip(fruns["lanes"], fruns["one run per call"], strict=True))
            n_steps = n_fixed * int(round(t_sim / DT))
            fbase = statistics.median(fcpu["one run per call"])
            for opt, v in fcpu.items():
                c = statistics.median(v)
                out.append(dict(workload=workload, option=f"engine batch of {n_fixed}, {opt}",
                                integrator=integ, us_per_step=c / n_steps * 1e6,
                                whole_run_s=c, peak_mib=0.0, ratio_to_baseline=c / fbase,
                                dynamics=current_dynamics(), lanes=opt == "lanes",
                                per_run_ms=c / n_fixed * 1e3, cpu_s=c, equal_bitwise=fsame))
            print(f"  {'':9s} {integ}: {n_fixed} runs, engine CPU per step: one run per call "
                  f"{fbase / n_steps * 1e6:.3f} us, lanes {out[-1]['us_per_step']:.3f} us: "
                  f"ratio {out[-1]['ratio_to_baseline']:.3f}; equal bit for bit: {fsame}")
        # the whole batch through simulate_batch (a sweep chunk's call), wall time
        sims = {}
        for opt in ("one run per call", "lanes"):
            def sim(opt: str = opt, loops: list = loops, q0s: list = q0s,
                    v0s: list = v0s) -> None:
                with lanes.use_lanes(opt == "lanes"):
                    simulate_batch(loops, q0s, v0s, t_sim, method="DOP853", threads=1)
            sims[f"simulate_batch, {opt}"] = sim
        times: dict[str, list[float]] = {k: [] for k in sims}
        for _ in range(repeats):
            for k, fn in sims.items():
                t0 = time.perf_counter()
                fn()
                times[k].append(time.perf_counter() - t0)
        b = statistics.median(times["simulate_batch, one run per call"])
        for k, v in times.items():
            el = statistics.median(v)
            out.append(dict(workload=workload, option=f"{k} ({n} runs, 1 thread)",
                            integrator="DOP853", us_per_step=el / n_eval * 1e6,
                            whole_run_s=el, peak_mib=0.0, ratio_to_baseline=el / b,
                            dynamics=current_dynamics(), lanes=k.endswith("lanes"),
                            per_run_ms=el / n * 1e3))
        print(f"  {'':9s} simulate_batch wall per run: one run per call {b / n * 1e3:.3f} ms, "
              f"lanes {out[-1]['per_run_ms']:.3f} ms: ratio {out[-1]['ratio_to_baseline']:.3f}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="1 s workloads, 1 repeat (smoke test)")
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--only", choices=("sampled", "camera", "sweep", "delay", "energy",
                                       "dynamics", "lanes"),
                    default=None,
                    help="run one section only")
    args = ap.parse_args(argv)
    t_sim = 1.0 if args.quick else T_SIM
    repeats = 1 if args.quick else args.repeats
    steps = int(round(t_sim / DT))
    records: list[dict[str, Any]] = []
    started = time.perf_counter()
    print(f"coopreach benchmarks, {time.strftime('%Y-%m-%d')}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}, Pinocchio {pin.__version__}, "
          f"compiled loop {'built' if available() else 'NOT built'}")
    print(f"{'workload':9s} {'option':34s} {'integ':6s} {'us/step':>9s} {'run [s]':>8s} "
          f"{'peak MiB':>9s} {'ratio':>7s}")

    def record(workload: str, option: str, integrator: str, whole: float, n_steps: int,
               peak: float, base: float | None) -> None:
        us = whole / n_steps * 1e6
        ratio = us / base if base else 1.0
        records.append(dict(workload=workload, option=option, integrator=integrator,
                            us_per_step=us, whole_run_s=whole, peak_mib=peak,
                            ratio_to_baseline=ratio, dynamics=current_dynamics()))
        print(f"{workload:9s} {option:34s} {integrator:6s} {us:9.2f} {whole:8.3f} {peak:9.2f} "
              f"{ratio:7.3f}")

    def batch_over_floor(rec: dict[str, Any], floor: float | None, threads: int) -> None:
        # a batch's CPU time per scenario step (wall time x threads) over the floor's
        if floor:
            rec["compiled_over_floor"] = rec["us_per_step"] * threads / floor
            print(f"  {'':9s} batch CPU per step / C++ floor = {rec['compiled_over_floor']:.2f}")

    def sampled_section() -> None:  # issue 14/17: at most 1.3x the continuous run
        for rec in bench_sampled(t_sim, repeats):
            record(*rec)

    def camera_section() -> None:  # issue 15: what a camera in the loop costs
        for *rec, extra in bench_camera(min(t_sim, CAMERA_T_SIM), repeats):
            record(*rec)
            records[-1].update(extra)
            if extra["python_only_terms"]:
                print(f"  {'':9s} on the {extra['backend']} path: "
                      f"{', '.join(extra['python_only_terms'])} have no compiled form")

    def sweep_section() -> None:  # issues 8, 17: runs per second, local pool and Dask
        try:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from sweep_bench import bench_sweep
        except ImportError as exc:
            print(f"  sweep benchmark skipped ({exc})")
            return
        for rec in bench_sweep(n_runs=100 if args.quick else 1000, t_final=t_sim,
                               repeats=1 if args.quick else 3):
            records.append(rec)
            print(f"{rec['workload']:9s} {rec['option']:34s} {rec['integrator']:6s} "
                  f"{rec['us_per_step']:9.2f} {rec['whole_run_s']:8.3f} "
                  f"{rec['peak_mib']:9.2f} {rec['ratio_to_baseline']:7.3f}  "
                  f"{rec['runs_per_s']:.1f} runs/s")

    def delay_section() -> None:  # issues 13, 17: delayed couplings and the wave channel
        from dataclasses import replace

        sc = scenarios.get("planar2-shared-base")
        sc_d = replace(sc, delay_left=0.02, delay_right=0.02)
        for integ, kw in (("rk4", dict(method="rk4", dt=DT)), ("DOP853", {})):
            for label in ("mirror", "velocity"):
                opts = {
                    f"{label} undelayed (baseline)": lambda kw=kw, label=label: sc.simulate(
                        label, t_final=t_sim, backend="compiled", **kw),
                    f"{label} delayed 20 ms, compiled": lambda kw=kw, label=label:
                        sc_d.simulate(label, t_final=t_sim, backend="compiled", **kw),
                }
                res = interleaved(opts, repeats)
                b = res[f"{label} undelayed (baseline)"][0] / steps * 1e6
                for opt, (el, peak) in res.items():
                    record("W1-delay", opt, integ, el, steps, peak, b)
        # the wave channel (fixed-step only), compiled against the undelayed mirror spring
        # and against its Python path, in the same run
        for integ in ("rk4", "euler"):
            kw = dict(method=integ, dt=DT)
            base, fast, slow = ("mirror undelayed (baseline)", "wave channel 20 ms, compiled",
                                "wave channel 20 ms, python")
            res = interleaved({
                base: lambda kw=kw: sc.simulate("mirror", t_final=t_sim, backend="compiled",
                                                **kw),
                fast: lambda kw=kw: sc_d.simulate("wave", t_final=t_sim, backend="compiled",
                                                  **kw),
                slow: lambda kw=kw: sc_d.simulate("wave", t_final=t_sim, backend="python",
                                                  **kw)}, repeats)
            b = res[base][0] / steps * 1e6
            for opt, (el, peak) in res.items():
                record("W1-delay", opt, integ, el, steps, peak, b)
                if opt == fast:
                    records[-1]["compiled_over_python"] = el / res[slow][0]
            print(f"  {'':9s} wave channel {integ}: compiled {res[fast][0] / steps * 1e6:.2f} "
                  f"us/step = {res[fast][0] / res[base][0]:.2f}x the undelayed run, "
                  f"{res[fast][0] / res[slow][0]:.4f}x the Python path "
                  f"({res[slow][0] / steps * 1e6:.1f} us/step)")

    def energy_section() -> None:  # issue 27: an energy term on the engine, at most 1.5x
        for rec in bench_energy(t_sim, repeats):
            record(*rec)

    def dynamics_section() -> None:  # issue 28: generated dynamics against Pinocchio's
        t_dyn = 6.0 if args.quick else 60.0
        for workload, name, goal in (("W1-dynamics", "planar2-shared-base", 0.30),
                                     ("W2-dynamics", "panda-pair", 0.45)):
            sc = scenarios.get(name)
            runs = {}

            def one(dyn: str, sc: Any = sc, runs: dict = runs) -> None:
                with use_dynamics(dyn):
                    runs[dyn] = sc.simulate(t_final=t_dyn, method="DOP853",
                                            backend="compiled")

            one("generated")  # warm: generated (or loaded from the cache) and compiled
            one("pinocchio")
            if not runs["generated"].info.get("n_evaluations"):
                print(f"  {workload}: no run")
                continue
            # wall time (interleaved, median) and this process's CPU time (median): on a
            # shared machine the CPU time is the steadier of the two
            cpu: dict[str, list[float]] = {"pinocchio (baseline)": [], "generated": []}

            def timed(dyn: str, key: str, cpu: dict = cpu) -> Callable[[], None]:
                def run() -> None:
                    c0 = time.process_time()
                    one(dyn)
                    cpu[key].append(time.process_time() - c0)
                return run

            res = interleaved({"pinocchio (baseline)": timed("pinocchio", "pinocchio (baseline)"),
                               "generated": timed("generated", "generated")}, max(repeats, 7))
            cpu_med = {k: statistics.median(v) for k, v in cpu.items()}
            n_eval = runs["pinocchio"].info["n_evaluations"]
            b = res["pinocchio (baseline)"][0] / n_eval * 1e6
            for opt, (el, peak) in res.items():  # us/step: per evaluation of the baseline
                record(workload, f"dynamics {opt}", "DOP853", el, n_eval, peak, b)
                records[-1]["dynamics"] = "pinocchio" if opt.startswith("pinocchio") else (
                    "generated")
                records[-1]["n_evaluations"] = runs[records[-1]["dynamics"]].info[
                    "n_evaluations"]
                records[-1]["cpu_s"] = cpu_med[opt]
                records[-1]["cpu_ratio_to_baseline"] = cpu_med[opt] / cpu_med[
                    "pinocchio (baseline)"]
            a, g = runs["pinocchio"], runs["generated"]
            gap = max(np.abs(a.x_left - g.x_left).max(), np.abs(a.x_right - g.x_right).max())
            ratio = res["generated"][0] / res["pinocchio (baseline)"][0]
            records[-1]["path_gap_m"] = float(gap)
            cpu_ratio = cpu_med["generated"] / cpu_med["pinocchio (baseline)"]
            print(f"  {'':9s} {name} {t_dyn:g} s: generated / pinocchio = {ratio:.3f} wall, "
                  f"{cpu_ratio:.3f} CPU (goal <= {goal:.2f}: "
                  f"{'met' if ratio <= goal else 'NOT met'}); end points equal to {gap:.1e} m "
                  f"(goal 1e-9); pinocchio {b:.2f} us per evaluation of the whole run")

        # a 400-run sweep of 10 s seed 000 runs on 2 workers (local pool), per dynamics
        try:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            import tempfile

            from sweep_bench import DT_OUT, SCENARIO, WORKERS, _timed

            from coopreach.sweep import SweepSpec
        except ImportError as exc:
            print(f"  dynamics sweep skipped ({exc})")
            return
        n_sweep = 40 if args.quick else 400

        def engine_seconds(dyn: str, repeats: int = 15) -> float:
            """CPU time [s] of the engine's run_adaptive alone for one 10 s seed 000 run."""
            sc = scenarios.get(SCENARIO)
            loop = sc.closed_loop()
            with use_dynamics(dyn):
                fast = compile_loop(loop)
            t_out = output_times(10.0, DT_OUT)
            q0, v0 = sc.q0(), np.zeros(sc.system.nv)
            times = []
            for _ in range(repeats):
                c0 = time.process_time()
                run_many_adaptive([fast], [q0], [v0], t_out, "DOP853", DEFAULT_RTOL,
                                  DEFAULT_ATOL, BLOWUP_LIMIT, [10**9], [math.inf], 1)
                times.append(time.process_time() - c0)
            return statistics.median(times)

        rates: dict[str, list[float]] = {"pinocchio": [], "generated": []}
        # CPU time per run of the sweep's own process and of its pool's workers (children:
        # with the memory sampler of _timed, a few ms a sweep), to split a run's cost into
        # the engine's and the rest (worker, parent, IPC, all on the same cores)
        cpu: dict[str, list[tuple[float, float]]] = {"pinocchio": [], "generated": []}

        def children_cpu() -> float:
            r = resource.getrusage(resource.RUSAGE_CHILDREN)
            return r.ru_utime + r.ru_stime

        with tempfile.TemporaryDirectory(prefix="coopreach-dyn-") as tmp:
            for rep in range(1 if args.quick else 3):
                for dyn in rates:
                    spec = SweepSpec.from_dict({
                        "sweep": {"scenario": SCENARIO, "mode": "random", "seed": 0,
                                  "samples": n_sweep},
                        "random": {"lam": {"low": 0.25, "high": 1.0}},
                        "fixed": {"q0_perturbation": 0.02},
                        "run": {"t_final": 10.0, "dt_out": DT_OUT, "chunk_size": 16,
                                "dynamics": dyn}})
                    c0, k0 = time.process_time(), children_cpu()
                    wall = _timed(spec, Path(tmp) / f"{dyn}-{rep}", workers=WORKERS)[0]
                    cpu[dyn].append(((time.process_time() - c0) / n_sweep,
                                     (children_cpu() - k0) / n_sweep))
                    rates[dyn].append(n_sweep / wall)
        engine_s = {dyn: engine_seconds(dyn) for dyn in rates}
        for dyn, r in rates.items():
            rps = statistics.median(r)
            # the ceiling: every worker busy in the engine alone, 2 / (engine time of one run)
            ceiling = WORKERS / engine_s[dyn]
            parent_s = statistics.median(c[0] for c in cpu[dyn])
            workers_s = statistics.median(c[1] for c in cpu[dyn])
            records.append(dict(workload="W1-dynamics-sweep", option=f"sweep, {dyn}",
                                integrator="DOP853", us_per_step=0.0, whole_run_s=n_sweep / rps,
                                peak_mib=0.0, ratio_to_baseline=statistics.median(rates[
                                    "pinocchio"]) / rps, dynamics=dyn, runs_per_s=rps,
                                engine_s_per_run=engine_s[dyn], ceiling_runs_per_s=ceiling,
                                share_of_ceiling=rps / ceiling, parent_cpu_s_per_run=parent_s,
                                workers_cpu_s_per_run=workers_s,
                                overhead_cpu_s_per_run=parent_s + workers_s - engine_s[dyn]))
            print(f"W1-dynamics-sweep {n_sweep} runs of 10 s, {WORKERS} workers, {dyn}: "
                  f"{rps:.1f} runs/s; engine {engine_s[dyn] * 1e3:.2f} ms CPU per run, ceiling "
                  f"{WORKERS} / engine = {ceiling:.0f} runs/s, share {rps / ceiling:.0%} "
                  f"(goal >= 80 %); CPU per run: workers {workers_s * 1e3:.2f} ms + parent "
                  f"{parent_s * 1e3:.2f} ms, of which not the engine "
                  f"{(parent_s + workers_s - engine_s[dyn]) * 1e3:.2f} ms")
        ratio = statistics.median(rates["generated"]) / statistics.median(rates["pinocchio"])
        print(f"  {'':9s} sweep runs/s generated / pinocchio = {ratio:.2f} (goal >= 4)")

    def lanes_section() -> None:  # issue 28: batches in SIMD lanes, per run <= 0.5x
        records.extend(bench_lanes(t_sim, 32 if args.quick else LANES_BATCH, max(repeats, 3)))

    if args.only is not None:
        {"sampled": sampled_section, "camera": camera_section,
         "sweep": sweep_section, "delay": delay_section,
         "energy": energy_section, "dynamics": dynamics_section,
         "lanes": lanes_section}[args.only]()
        print(f"finished in {time.perf_counter() - started:.0f} s")
        if args.json:
            args.json.write_text(json.dumps(records, indent=2))
        return 0

    # ---- goal 1: fixed step, W1 and W2 ----------------------------------------------------
    for workload, name in (("W1", "planar2-shared-base"), ("W2", "panda-pair")):
        sc = scenarios.get(name)
        base = Straightforward(sc)
        mj = mujoco_w1(sc) if workload == "W1" else None
        for integ in ("euler", "rk4"):
            opts: dict[str, Callable[[], Any]] = {
                "straightforward (baseline)": lambda integ=integ, base=base: base.run(
                    steps, integ),
                "coopreach python backend": lambda integ=integ, sc=sc: sc.simulate(
                    "mirror", t_final=t_sim, method=integ, dt=DT, backend="python"),
                "coopreach compiled (default)": lambda integ=integ, sc=sc: sc.simulate(
                    "mirror", t_final=t_sim, method=integ, dt=DT, backend="compiled"),
            }
            if mj is not None and integ == "euler":
                opts["mujoco, same controller in Python"] = lambda mj=mj: mj(steps)
            res = interleaved(opts, repeats, memory={
                "straightforward (baseline)": lambda integ=integ, base=base: base.run(
                    steps // 10, integ)})
            b = res["straightforward (baseline)"][0] / steps * 1e6
            for opt, (el, peak) in res.items():
                record(workload, opt, integ, el, steps, peak, b)
            floor = cxx_floor(sc, 4 if integ == "rk4" else 1)
            if floor is not None:
                record(workload, "C++ floor: Jacobians + end frames + ABA, per step", integ,
                       floor * steps * 1e-6, steps, 0.0, b)
                comp = next(r["us_per_step"] for r in records if r["workload"] == workload
                            and r["integrator"] == integ
                            and r["option"] == "coopreach compiled (default)")
                records[-1]["compiled_over_floor"] = comp / floor
                print(f"  {'':9s} compiled run / C++ floor = {comp / floor:.2f}")

    # ---- goal 2: the default simulation of seed 000 (60 s) to 1e-6 m ----------------------
    sc = scenarios.get("planar2-shared-base")
    t60 = 6.0 if args.quick else 60.0
    n60 = int(round(t60 / DT))
    ref = sc.simulate(t_final=t60, rtol=1e-13, atol=1e-15)
    base = Straightforward(sc)
    res = interleaved({"straightforward rk4 1 ms (baseline)": lambda: base.run(n60, "rk4"),
                       "coopreach default (DOP853 compiled)": lambda: sc.simulate(t_final=t60),
                       # a callback keeps scipy stepping (the C++ driver has no Python hook)
                       "DOP853 by scipy, compiled rhs": lambda: sc.simulate(
                           t_final=t60, backend="compiled", callback=lambda t, q, v: None),
                       "coopreach default, python backend": lambda: sc.simulate(
                           t_final=t60, backend="python")}, repeats,
                      memory={"straightforward rk4 1 ms (baseline)": lambda: base.run(1000, "rk4")})
    b = res["straightforward rk4 1 ms (baseline)"][0] / n60 * 1e6
    for opt, (el, peak) in res.items():
        record("W1-60s", opt, "rk4" if "rk4" in opt else "DOP853", el, n60, peak, b)
    default = sc.simulate(t_final=t60)
    err = max(np.abs(default.x_left - ref.x_left).max(),
              np.abs(default.x_right - ref.x_right).max())
    print(f"  default accuracy on seed 000 over {t60:g} s: {err:.2e} m end-point error "
          f"against rtol 1e-13 ({default.info['n_evaluations']} evaluations)")

    # ---- goal 3: batches --------------------------------------------------------------------
    n_batch = 32 if args.quick else 256
    rng = np.random.default_rng(0)
    couplings = ("none", "joint", "mirror", "velocity", "output")
    loops, q0s, v0s, scs = [], [], [], []
    for i in range(n_batch):
        s = scenarios.get("planar2-shared-base", lam=float(rng.uniform(0.1, 1.0)),
                          Kd=np.diag(rng.uniform(1.0, 5.0, 2)),
                          left_mass_scale=float(rng.choice([1.0, 2.0, 5.0])),
                          q0_left=np.radians([-90.0, 0.0]) + rng.normal(0, 0.1, 2))
        scs.append((s, couplings[i % 5]))
        loops.append(s.closed_loop(couplings[i % 5]))
        q0s.append(s.q0())
        v0s.append(np.zeros(4))
    res = interleaved({
        f"batch of {n_batch}, 1 thread": lambda: simulate_batch(
            loops, q0s, v0s, t_sim, method="euler", dt=DT, threads=1),
        f"batch of {n_batch}, 2 threads": lambda: simulate_batch(
            loops, q0s, v0s, t_sim, method="euler", dt=DT, threads=2),
    }, repeats)
    base_euler = next(r["us_per_step"] for r in records
                      if r["workload"] == "W1" and r["integrator"] == "euler"
                      and r["option"].startswith("straightforward"))
    floor_w1 = next((r["us_per_step"] for r in records if r["workload"] == "W1"
                     and r["integrator"] == "euler" and r["option"].startswith("C++ floor")),
                    None)
    for opt, (el, peak) in res.items():
        record("W1-batch", opt + " (per scenario)", "euler", el, steps * n_batch, peak,
               base_euler)
        batch_over_floor(records[-1], floor_w1, 2 if "2 threads" in opt else 1)
    w2_batch(t_sim, repeats, record, records, batch_over_floor)
    batch = simulate_batch(loops[:5], q0s[:5], v0s[:5], t_sim, method="euler", dt=DT)
    single = [s.simulate(c, t_final=t_sim, method="euler", dt=DT, backend="python")
              for s, c in scs[:5]]
    diff = max(np.abs(a.q - b.q).max() for a, b in zip(batch, single, strict=True))
    print(f"  batch vs one-at-a-time Python runs: max |Δq| = {diff:.1e} rad")

    # ---- goal 4: memory of 1000 W1 scenarios -----------------------------------------------
    n_mem = 100 if args.quick else 1000
    mem_loops = [loops[i % n_batch] for i in range(n_mem)]
    def mem_run() -> Any:
        return simulate_batch(mem_loops, [q0s[i % n_batch] for i in range(n_mem)],
                              [v0s[0]] * n_mem, t_sim, method="euler", dt=DT, threads=2)

    t0 = time.perf_counter()
    mem_run()
    el = time.perf_counter() - t0
    peak, out = peak_memory(mem_run)
    samples = len(out[0].t)
    record("W1-batch", f"batch of {n_mem}, memory ({samples} samples each)", "euler", el,
           steps * n_mem, peak, base_euler)
    print(f"  {n_mem} trajectories of {samples} samples: peak traced memory {peak:.0f} MiB "
          f"({peak / n_mem * 1024:.0f} KiB per run; every internal step would be "
          f"{steps / (samples - 1):.0f}x more)")

    # ---- generated dynamics (issue 28): against native Pinocchio, 60 s DOP853 runs --------
    dynamics_section()
    lanes_section()

    # ---- delayed couplings (issue 13): 20 ms each way against the undelayed coupling -------
    # goal: at most 1.3x the undelayed run per simulated second, fixed-step and adaptive
    delay_section()
    energy_section()

    # ---- carrying together (issue 16): closed chain against the free pair -----------------
    for rec in bench_carry(0.2 if args.quick else CARRY_T_SIM, repeats):
        record(*rec)

    # ---- a digital controller at 1 kHz (issues 14, 17) ----------------------------------
    sampled_section()

    # ---- camera in the loop (issue 15) ----------------------------------------------------
    camera_section()

    # ---- sweeps (issues 8, 17) --------------------------------------------------------------
    if not args.skip_sweep:
        sweep_section()

    print(f"finished in {time.perf_counter() - started:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(records, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
