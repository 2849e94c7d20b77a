"""The ROS 2 bridge over real DDS: `coopreach ros plant` and `coopreach ros controller` as two
processes, talking over Fast DDS on the loopback interface of a network namespace each test
makes (`unshare -n`, `ip link set lo up`: no other interface exists there, so no traffic can
leave it), with ROS_DOMAIN_ID fixed and discovery limited to localhost.

Skipped without the extra (rclpy) or where network namespaces are not permitted. Every
process is in one process group, killed on a timeout or a failure.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason='the DDS tests need the ROS 2 extra: pip install '
                                    '"coopreach[ros]"')

ROOT = Path(__file__).resolve().parent.parent
RUN_TIMEOUT_S = 45.0
"""A pair of nodes: two interpreters' start (~1.5 s each), discovery (~1 s), the run and the
controller's 1 s watchdog take ~7 s here; the rest is room for a loaded CI machine."""
LOCKSTEP_TOL = 1e-9
"""rad: the issue's bound; lockstep repeats `coopreach run`'s arithmetic (float64 positions
over DDS are exact), measured 2.8e-17 rad."""


def _netns_works() -> str | None:
    """``None`` when ``unshare -n`` with a loopback works here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip is not installed"
    try:
        done = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"],
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unshare -n failed: {exc}"
    if done.returncode:
        return f"network namespaces are not permitted here: {done.stderr.strip()[:200]}"
    return None


_WHY = _netns_works()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))

SCRIPT = """
set -u
ip link set lo up
[ "$(ip -o link show | wc -l)" -eq 1 ] || { echo "an interface besides lo"; exit 97; }
$PY -m coopreach ros controller planar2-shared-base --set rate_hz=100 $CTRL_ARGS &
cpid=$!
$PY -m coopreach ros plant planar2-shared-base --set rate_hz=100 --no-plots $PLANT_ARGS
rc=$?
wait $cpid
crc=$?
[ $rc -eq 0 ] || exit $rc
exit $crc
"""


def _pair(tmp_path: Path, plant_args: str, ctrl_args: str = "") -> subprocess.CompletedProcess:
    env = dict(os.environ, PY=sys.executable, PLANT_ARGS=plant_args, CTRL_ARGS=ctrl_args,
               PYTHONPATH=str(ROOT), ROS_DOMAIN_ID="77", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(tmp_path / "ros-log"))
    proc = subprocess.Popen(["unshare", "-n", "bash", "-c", SCRIPT], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    finally:
        try:  # nothing of the group may outlive the test
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    done = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-2000:])
    return done


def _run_info(folder: Path) -> dict:
    with np.load(folder / "trajectory.npz") as z:
        return json.loads(str(z["info_json"]))


@pytest.mark.slow
def test_lockstep_over_dds_is_coopreach_run(tmp_path):
    from coopreach import scenarios
    from coopreach.scenarios import settings

    done = _pair(tmp_path, "--lockstep --t-final 0.3 --out out", "--t-final 0.3")
    folder = tmp_path / "out" / "planar2-shared-base"
    with np.load(folder / "trajectory.npz") as z:
        q = z["q"]
    sc, label, _ = settings.configure(scenarios.get("planar2-shared-base"), {"rate_hz": 100.0})
    ref = sc.simulate(label, t_final=0.3)
    assert q.shape == ref.q.shape == (31, 4)
    assert np.abs(q - ref.q).max() <= LOCKSTEP_TOL
    info = _run_info(folder)
    assert info["ros_mode"] == "lockstep" and info["ros_commands_received"] == 31
    assert "stopped by t_final" in done.stdout
    assert (folder / "summary.json").is_file()


@pytest.mark.slow
def test_real_time_over_dds_reports_rate_and_latency(tmp_path, record_property):
    """The controller runs until the states stop: its watchdog commands zero effort and
    says so in one line. Rate and latency are reported; the bounds are loose (a loaded
    2-core CI machine), the numbers measured here are in docs/guide/real_robot.rst."""
    done = _pair(tmp_path, "--t-final 0.5 --out out")
    info = _run_info(tmp_path / "out" / "planar2-shared-base")
    for key in ("ros_achieved_rate_hz", "ros_latency_median_s", "ros_latency_p99_s"):
        record_property(key, info[key])
    print({k: v for k, v in info.items() if k.startswith("ros_")})
    assert info["ros_mode"] == "real time" and info["ros_samples"] == 51
    assert info["ros_achieved_rate_hz"] > 50.0  # 100 Hz asked; half of it: a broken clock
    assert info["ros_commands_received"] >= 40  # most states answered
    assert 0 < info["ros_latency_median_s"] <= info["ros_latency_p99_s"] < 0.5
    warnings = [line for line in done.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "commanded zero effort" in warnings[0]


@pytest.mark.slow
def test_a_plant_without_controller_exits_2_in_one_line(tmp_path):
    """Discovery finds no controller within --wait: one line, status 2, no run folder."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID="77",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(tmp_path / "log"))
    script = (f"ip link set lo up && exec {sys.executable} -m coopreach ros plant "
              "planar2-shared-base --set rate_hz=100 --t-final 0.1 --wait 1 --out out")
    proc = subprocess.Popen(["unshare", "-n", "bash", "-c", script], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 2
    assert err.count("\n") == 1 and "no controller within 1 s" in err
    assert not (tmp_path / "out").exists()
