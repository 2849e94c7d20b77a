"""Issue 25, hangs and budgets: runs that never ended now stop with one line (D1, D2, D5, D15).

Each CLI case runs ``python -m coopreach`` in a subprocess with a hard timeout, so a
regression fails here instead of hanging the suite. Wall-time bounds are stated with their
reasons; the measured times (2026-12-24, 2 shared cores) are in the comments.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from coopreach import scenarios, simulate
from coopreach.exceptions import BudgetExceeded, OptionError, SimulationDiverged
from coopreach.sampled import Encoders
from coopreach.sim import simulate_sampled
from coopreach.terms import Term
from coopreach.terms.base import stacked

ROOT = Path(__file__).resolve().parents[1]
HANG = 60.0
"""Hard timeout of a subprocess [s]: every case below ends in under 3 s here; before the
fixes they ran forever (D1, ignoring SIGTERM) or for minutes (stiff, D2)."""
START_S = 10.0
"""Bound on a refusal before the run [s]: the CLI's start (imports, the scenario's model)
takes ~0.5 s here; 10 s leaves room for a loaded machine and is far below any hang."""


def cli(*args: str, env: dict[str, str] | None = None, timeout: float = HANG
        ) -> tuple[subprocess.CompletedProcess[str], float]:
    """Run ``coopreach ARGS`` with the budgets of ``env``; (the process, its wall time [s])."""
    full = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "coopreach", *args], capture_output=True,
                          text=True, env=full, timeout=timeout, cwd=ROOT)
    return proc, time.monotonic() - t0


def one_line(proc: subprocess.CompletedProcess[str]) -> str:
    """The single line on stderr (and no traceback)."""
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert len(lines) == 1, proc.stderr[-2000:]
    return lines[0]


@pytest.fixture()
def out_dir(tmp_path: Path) -> str:
    return str(tmp_path / "out")


# --- D1: non-finite models and right-hand sides ------------------------------------------

@pytest.mark.parametrize("setting", ["left_mass_scale=1e308", "right_mass_scale=1e308",
                                     "left_mass_scale=1e-308"])
def test_a_mass_scale_that_breaks_the_model_is_refused_before_the_run(setting, out_dir):
    """Two layers refuse it: beyond ±1e12 the input bound of every number (issue 25 D3),
    inside it (1e-308) the mass-matrix check of the scaled model."""
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--t-final", "1", "--out",
                     out_dir, "--set", setting, env={"COOPREACH_MAX_WALL_S": "3"})
    line = one_line(proc)
    assert proc.returncode == 2, line
    assert ("mass scale" in line and "use a factor nearer 1" in line
            or "must lie within ±1e+12" in line), line
    assert wall < START_S, wall  # measured 0.5 s


@pytest.mark.parametrize("scale", [1e308, 1e-308])
def test_the_scaled_model_is_checked_behind_the_input_bound(scale):
    """The API path (no --set bound): the scaled model itself is refused."""
    from coopreach.exceptions import ModelError

    with pytest.raises(ModelError, match="use a factor nearer 1"):
        scenarios.get("planar2-shared-base", left_mass_scale=scale).system  # noqa: B018


@pytest.mark.parametrize("method", ["DOP853", "RK23"])  # the engine's, scipy's stepping
def test_a_nan_right_hand_side_diverges_at_once(method):
    """K_d = 1e308 × K_d (past the CLI's input bound, so given through the API): τ = −K_d v
    is inf − inf = nan; the nan step looped forever."""
    import warnings

    sc = scenarios.get("planar2-shoulders")
    sc = scenarios.get("planar2-shoulders", Kd=1e308 * np.asarray(sc.Kd, dtype=float))
    start = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the overflowing gain checks
        with pytest.raises(SimulationDiverged, match="diverged at t = 0 s"):
            sc.simulate(t_final=1.0, method=method, enforce_theorem=False, max_wall_s=3.0)
    assert time.monotonic() - start < START_S  # measured 0.47 s for both


@dataclass(frozen=True, eq=False)
class NanAfter(Term):
    """A user's term whose torque turns nan at t >= t_nan [s] (a bug in a user's law)."""

    t_nan: float = 0.05
    kind = "nan_after"
    part = "left"

    def dissipative(self, s):
        bad = np.nan if s.t >= self.t_nan else 0.0
        return stacked(s.system, 0, bad * s.v_of(0) + bad)

    def dissipation(self, s):
        return 0.0


@pytest.mark.parametrize("t_nan", [0.0, 0.05])
def test_a_user_term_whose_torque_is_nan_diverges_within_the_budget(t_nan):
    """At the start (nan f at y0: nan step) and later (nan trial stages: rejections).

    With the fix the run stops with SimulationDiverged; without it the nan step spun in
    scipy's rejection loop until the wall budget (5 s here) ended it with BudgetExceeded.
    """
    sc = scenarios.get("planar2-shared-base")
    loop = sc.closed_loop().with_terms(NanAfter(t_nan))
    t0 = time.monotonic()
    with pytest.raises(SimulationDiverged) as info:
        simulate(loop, sc.q0(), np.zeros(sc.system.nv), 0.2, max_wall_s=5.0)
    assert info.value.t <= t_nan + 0.01 + 1e-12  # within an output period of the nan
    assert time.monotonic() - t0 < 5.0  # under the wall budget: not stopped by it


# --- stiffness ------------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["DOP853", "RK23"])
def test_a_stiff_run_says_so_within_seconds(method, out_dir):
    """K_d = 1e9: h ~ 1e-10 s, ~1e11 evaluations for 1 s (the budget: 1e8, minutes)."""
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--t-final", "1", "--out",
                     out_dir, "--set", "Kd=1e9", "--set", f"method={method}")
    line = one_line(proc)
    assert proc.returncode == 2, line
    assert f"too stiff for the explicit integrator {method}" in line, line
    assert "lower the gains" in line and "'rk4'" in line, line
    # two watch windows of <= 1 s each after the start: measured 2.0 s (engine), 2.5 s
    # (scipy); before, 154-235 s
    assert wall < 20.0, wall


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_the_stiffness_watch_leaves_runs_that_meet_or_only_cross_their_budget(backend):
    """A budget of 2× and ½× the run's own evaluations (windows of 1/100 of it).

    At 2× the run ends as without a budget (the same numbers); at ½× it stops at the budget
    itself, not as "too stiff" (it projects ~2× the budget, below the watch's 10×).
    """
    sc = scenarios.get("planar2-shared-base")
    loop, q0, v0 = sc.closed_loop(), sc.q0(), np.zeros(sc.system.nv)
    run = dict(backend=backend, method="DOP853" if backend == "compiled" else "RK45")
    free = simulate(loop, q0, v0, 0.5, **run)
    n = free.info["n_evaluations"]
    tight = simulate(loop, q0, v0, 0.5, max_evaluations=2 * n, **run)
    np.testing.assert_array_equal(tight.q, free.q)  # bit-identical: the watch only reads
    with pytest.raises(BudgetExceeded, match="over its budget of") as info:
        simulate(loop, q0, v0, 0.5, max_evaluations=n // 2, **run)
    assert "too stiff" not in str(info.value)


# --- D2: sampled runs' budgets ----------------------------------------------------------

def test_a_sampled_run_over_its_evaluation_budget_is_refused_before_it_starts(out_dir):
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--t-final", "100", "--out",
                     out_dir, "--set", "rate_hz=1e6",
                     env={"COOPREACH_MAX_WALL_S": "3", "COOPREACH_MAX_EVALUATIONS": "1e6"})
    line = one_line(proc)
    assert proc.returncode == 2, line
    assert "needs 400,000,000 right-hand-side evaluations" in line, line  # 1e8 periods × 4
    assert wall < START_S, wall  # measured 0.49 s


def test_a_sampled_run_stops_at_its_wall_budget(out_dir):
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--t-final", "100", "--out",
                     out_dir, "--set", "rate_hz=1e6",
                     env={"COOPREACH_MAX_WALL_S": "1", "COOPREACH_MAX_EVALUATIONS": "1e10"})
    line = one_line(proc)
    assert proc.returncode == 2 and "wall time" in line, line
    # the 1 s budget, one engine call of ~0.1 s past it, the start (~0.5 s): measured 1.6 s
    assert wall < START_S, wall


def test_the_python_sampled_path_checks_the_wall_budget():
    sc = scenarios.get("linear-1dof-pair", rate_hz=1000.0)
    loop = sc.closed_loop("none")
    with pytest.raises(BudgetExceeded, match="wall time") as info:
        simulate_sampled(loop, sc.q0(), np.zeros(2), 100.0, rate_hz=1000.0,
                         backend="python", max_wall_s=0.3)
    assert 0 < info.value.partial.t[-1] < 100.0


# --- D5, D15: values the engine cannot count or quantise ---------------------------------

@pytest.mark.parametrize("rate", ["1e12", "1e308", "18446744073709551617"])
def test_a_huge_rate_is_refused_with_one_line(rate, out_dir):
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--t-final", "1", "--out",
                     out_dir, "--set", f"rate_hz={rate}")
    line = one_line(proc)
    # refused before the run: by the evaluation budget (1e12) or, beyond ±1e12, by the
    # bound on every number given to a parameter (issue 25 D3); either way one line, exit 2
    assert proc.returncode == 2 and ("right-hand-side evaluations" in line
                                     or "must lie within ±1e+12" in line), line
    assert wall < START_S, wall  # measured 0.47 s


def test_a_rate_beyond_the_engines_int_is_refused_even_within_the_budget():
    sc = scenarios.get("linear-1dof-pair")
    loop = sc.closed_loop("none")
    # 1e12 Hz: 1e10 periods per 10 ms output sample (> 2^31 - 1); 1e10 periods for 10 ms
    with pytest.raises(OptionError, match="the engine counts at most 2,147,483,647"):
        simulate_sampled(loop, sc.q0(), np.zeros(2), 0.01, rate_hz=1e12,
                         max_evaluations=10**11)


def test_an_encoder_step_below_the_exact_bound_is_refused(out_dir):
    proc, wall = cli("run", "planar2-shared-base", "--no-plots", "--out", out_dir,
                     "--set", "rate_hz=1000", "--set", "encoder_resolution_rad=1e-308")
    line = one_line(proc)
    assert proc.returncode == 2 and "below the smallest step 1e-11 rad" in line, line
    assert wall < START_S, wall
    assert Encoders(1e-11).resolution == 1e-11  # the bound itself is accepted
    assert Encoders(0.0).resolution == 0.0


# --- signals ---------------------------------------------------------------------------------

def _cpu_s(pid: int) -> float:
    """User + system CPU time [s] of process ``pid`` (Linux ``/proc/PID/stat``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (bit 15 of ``SigCgt``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


def _wait_until_in_the_engine(proc: subprocess.Popen) -> None:
    """Return once ``proc`` is inside its (endless) engine call, however loaded the machine.

    Wall-clock sleeps fail on a loaded machine (a 1.5 s sleep once came before the CLI had
    installed its SIGTERM handler, so the signal killed Python outright). CPU time does not
    depend on the load: the CLI installs its SIGTERM handler before it builds the run, and what
    it does between that and the engine takes ~0.3 s of CPU here, so 1.5 s of CPU after the
    handler is in place is in the engine.
    """
    deadline = time.monotonic() + HANG
    while not _catches_sigterm(proc.pid):
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the CLI never installed its SIGTERM handler"
        time.sleep(0.01)
    start = _cpu_s(proc.pid)
    while _cpu_s(proc.pid) - start < 1.5:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the run never reached the engine"
        time.sleep(0.02)


@pytest.mark.parametrize("sig, extra", [
    (signal.SIGTERM, ["--t-final", "1", "--set", "Kd=1e9"]),        # compiled adaptive
    (signal.SIGINT, ["--t-final", "100", "--set", "rate_hz=1e6"]),  # compiled sampled
])
def test_a_signal_stops_a_long_compiled_run_within_a_second(sig, extra, out_dir):
    """The engine polls the signals every 50 ms (budget.POLL_S).

    The budgets are raised so that only the signal can stop these runs (a stiff run that the
    watch lets go at a 1e12 budget; 1e8 sampled periods).
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT), COOPREACH_MAX_EVALUATIONS="1e12")
    proc = subprocess.Popen([sys.executable, "-m", "coopreach", "run", "planar2-shared-base",
                             "--no-plots", "--out", out_dir, *extra], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until_in_the_engine(proc)
        t0 = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=HANG)
        stopped = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    # measured 0.05-0.10 s (before: the sampled run 32 s, the adaptive never); 2 s bound:
    # the poll's 50 ms, an engine call's 0.1 s and the CLI's exit, on a loaded machine
    assert stopped < 2.0, stopped
