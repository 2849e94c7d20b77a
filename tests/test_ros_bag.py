"""`coopreach run NAME --bag DIR` writes a ROS 2 bag; `coopreach view DIR` and rclpy read it.

Skipped without rosbags (the ROS 2 extra: pip install "coopreach[ros]"); the rclpy check is
skipped without rclpy, the viewer check without meshcat.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rosbags", reason='bags need the ROS 2 extra: pip install "coopreach[ros]"')

from coopreach.cli import main  # noqa: E402
from coopreach.ros.bag import INFO_TOPIC, read_bag  # noqa: E402

NAME = "planar2-shared-base"


@pytest.fixture(scope="module")
def bag_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bag")
    argv = ["run", NAME, "--t-final", "0.3", "--set", "lam=0.3", "--out", str(tmp / "out"),
            "--bag", str(tmp / "bag"), "--no-plots", "--quiet"]
    assert main(argv) == 0
    with np.load(tmp / "out" / f"{NAME}" / "trajectory.npz") as z:
        ref = {k: z[k] for k in ("t", "q", "v_left", "v_right", "tau_left", "tau_right")}
    return tmp / "bag", ref


def test_bag_round_trip(bag_run):
    bag, ref = bag_run
    found = read_bag(bag)
    assert found.info["scenario"] == NAME and found.info["settings"] == {"lam": 0.3}
    assert found.info["joint_names"] == ["left_joint1", "left_joint2", "right_joint1",
                                         "right_joint2"]
    assert np.abs(found.t - ref["t"]).max() <= 1e-9  # stamps are whole nanoseconds
    assert np.array_equal(found.q, ref["q"])  # float64 in CDR: the same numbers
    assert np.array_equal(found.v, np.hstack([ref["v_left"], ref["v_right"]]))
    assert np.array_equal(found.effort, np.hstack([ref["tau_left"], ref["tau_right"]]))


def test_rclpy_reads_the_bags_bytes(bag_run):
    """ROS 2's own deserialiser (the one `ros2 bag play` uses) reads what rosbags wrote."""
    pytest.importorskip("rclpy", reason='needs rclpy: pip install "coopreach[ros]"')
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    bag, ref = bag_run
    positions = []
    with Reader(bag) as reader:
        for conn, stamp, raw in reader.messages():
            if conn.topic == INFO_TOPIC:
                assert json.loads(deserialize_message(raw, String).data)["scenario"] == NAME
            else:
                msg = deserialize_message(raw, JointState)
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
                positions.append(np.array(msg.position))
    assert np.array_equal(np.array(positions), ref["q"])


def test_view_replays_a_bag(bag_run, tmp_path):
    pytest.importorskip("meshcat", reason='the viewer needs pip install "coopreach[viz]"')
    bag, _ = bag_run
    html = tmp_path / "bag.html"
    assert main(["view", str(bag), "--html", str(html)]) == 0
    assert html.stat().st_size > 10_000


def test_bag_refuses_an_existing_folder_and_a_broken_bag(bag_run, tmp_path, capsys):
    bag, _ = bag_run
    assert main(["run", NAME, "--t-final", "0.1", "--out", str(tmp_path / "o"), "--bag",
                 str(bag), "--no-plots", "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before any work
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    assert main(["view", str(broken), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be read" in err
