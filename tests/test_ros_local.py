"""The ROS 2 bridge's two sides without ROS: the plant and the controller over an in-process link.

These run everywhere (no rclpy): they check the arithmetic the DDS tests (test_ros_dds.py)
then carry over real topics, and that the commands without the extra exit 2 in one line.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import OptionError, PeerTimeout
from coopreach.ros import names as rn
from coopreach.ros.controller import ControllerCore
from coopreach.ros.plant import run_plant
from coopreach.scenarios import settings

LOCKSTEP_TOL = 1e-9
"""rad: the issue's bound for lockstep against `coopreach run`. Both do the same arithmetic
in the same order (the plant is simulate_sampled's Python path, the compiled run agrees with
it to ~1e-15, tests/test_sampled_compiled.py), so what is measured is round-off, ~1e-16."""


class LocalLink:
    """The plant's link with the controller called in-process; ``drop`` loses answers."""

    def __init__(self, core: ControllerCore, drop: int = 0) -> None:
        self.core, self.drop = core, drop
        self.latencies: dict[int, float] = {}
        self.rejected = 0
        self._by_stamp: dict[int, np.ndarray] = {}
        self.published = 0

    def wait_for_peer(self, wait_s: float) -> None:
        pass

    def publish_state(self, stamp, q, v, effort) -> None:
        self.published += 1
        out_stamp, tau = self.core.on_state(stamp, self.core.names, q, v)
        if self.drop:
            self.drop -= 1
            return
        self._by_stamp[out_stamp] = tau
        self.latencies[out_stamp] = 0.0

    def command(self, stamp, timeout):
        return self._by_stamp.pop(stamp, None)

    def latest(self):
        return None


def _configured(**params):
    sc, label, _ = settings.configure(scenarios.get("planar2-shared-base"),
                                      {"rate_hz": 100.0, **params})
    return sc, label


def _core(sc, label) -> ControllerCore:
    return ControllerCore(sc.sampled_controller(sc.closed_loop(label)))


def test_lockstep_over_a_link_is_coopreach_run():
    """Encoder noise and the filtered velocity estimate included: the plant draws the noise
    and sends q_m, the controller differentiates it, as in one process."""
    sc, label = _configured(encoder_noise_rad=1e-4, encoder_resolution_rad=1e-5,
                            velocity_filter_hz=30.0)
    link = LocalLink(_core(sc, label))
    ros = run_plant(sc, label, 0.2, link, lockstep=True)
    ref = sc.simulate(label, t_final=0.2)
    assert ref.info["backend"] == "compiled"
    assert ros.q.shape == ref.q.shape == (21, 4)
    assert np.abs(ros.q - ref.q).max() <= LOCKSTEP_TOL
    for side in ("left", "right"):  # rad/s and N·m: 1e-6, the same round-off argument
        for part in ("v", "tau"):
            a, b = getattr(ros, f"{part}_{side}"), getattr(ref, f"{part}_{side}")
            assert np.abs(a - b).max() <= 1e3 * LOCKSTEP_TOL, (part, side)
    assert ros.info["ros_samples"] == 21 and ros.info["ros_mode"] == "lockstep"
    assert np.abs(ros.q[-1] - ros.q[0]).max() > 1e-3  # the arms moved: a real comparison


def test_a_lost_answer_is_asked_again_and_held():
    """The state is sent again after RESEND_S; the controller answers a repeated stamp with
    the command it computed (held), without stepping its filter again."""
    sc, label = _configured(velocity_filter_hz=30.0)
    core = _core(sc, label)
    link = LocalLink(core, drop=1)
    ros = run_plant(sc, label, 0.05, link, lockstep=True)
    assert core.held == 1 and core.computed == 6
    ref = sc.simulate(label, t_final=0.05)
    assert np.abs(ros.q - ref.q).max() <= LOCKSTEP_TOL


def test_no_answer_is_a_peer_timeout():
    sc, label = _configured()
    link = LocalLink(_core(sc, label), drop=10**6)
    with pytest.raises(PeerTimeout, match="coopreach ros controller"):
        run_plant(sc, label, 0.05, link, lockstep=True, wait_s=0.3)


def test_joint_names_prefixed_only_when_shared():
    assert rn.urdf_joint_names(scenarios.get("planar2-shared-base").system) == [
        "left_joint1", "left_joint2", "right_joint1", "right_joint2"]
    talos = rn.urdf_joint_names(scenarios.get("talos-arms").system)
    assert talos[0] == "arm_left_1_joint" and talos[7] == "arm_right_1_joint"


def test_stamps_and_labels_round_trip():
    period = 1 / 300
    for k in (0, 1, 7, 299, 10**6):
        stamp = rn.stamp_ns(k * period)
        assert rn.sample_index(stamp, period) == k
        assert rn.label_stamp(rn.command_label(stamp)) == stamp
    assert rn.label_stamp("effort") is None and rn.label_stamp("") is None
    with pytest.raises(OptionError, match="rate_hz"):
        rn.sample_index(rn.stamp_ns(0.5 * period), period)
    with pytest.raises(OptionError, match="not a ROS name"):
        rn.command_topic("effort-controller")


def test_controller_reorders_names_and_refuses_missing_ones():
    sc, label = _configured()
    core = _core(sc, label)
    q = sc.q0()
    names = core.names
    _, tau = core.on_state(0, names, q, np.zeros(4))
    other = _core(sc, label)
    _, tau_rev = other.on_state(0, names[::-1], q[::-1], np.zeros(4))
    assert np.array_equal(tau, tau_rev)
    with pytest.raises(OptionError, match="lacks joints"):
        _core(sc, label).on_state(0, names[:3], q[:3], np.zeros(3))


def test_camera_scenarios_are_refused():
    sc, label = _configured(camera="top")
    with pytest.raises(OptionError, match="true end points"):
        run_plant(sc, label, 0.05, None, lockstep=True)


def test_ros_commands_without_the_extra_exit_2_in_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rclpy", None)  # import rclpy raises ImportError
    for argv in (["ros", "plant", "planar2-shared-base"],
                 ["ros", "controller", "no-such-scenario"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and 'pip install "coopreach[ros]"' in err


def test_bag_without_rosbags_exits_2_before_any_work(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "rosbags", None)
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    argv = ["run", "planar2-shared-base", "--t-final", "0.1", "--out", str(tmp_path / "out"),
            "--bag", str(tmp_path / "bag"), "--no-plots", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install "coopreach[ros]"' in err
    assert list(tmp_path.iterdir()) == []
