"""Bad input to the ROS 2 bridge and to the engine's named spec, as an outside user gives it.

Each test is a probe that once ended in a traceback, a silent wrong result or a run written
as complete after its controller died; now it gets one line from coopreach's exceptions
(exit 2 on the command line). The DDS runs themselves are in tests/test_ros_dds.py; here the
transport is a stand-in, so only the bag tests need the extra (rosbags).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import DimensionError, PeerTimeout, UsageError
from coopreach.scenarios import settings

NAME = "planar2-shared-base"


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


# --- the command line ------------------------------------------------------------------

@pytest.mark.parametrize("role", ["plant", "controller"])
@pytest.mark.parametrize("name, kind", [("planar2-shoulders-carry", "carrying"),
                                        ("linear-1dof-ring", "team")])
def test_a_scenario_that_cannot_be_bridged_is_one_line(role, name, kind, capsys):
    """Was a TypeError traceback (``rate_hz`` is not a field of a carry or team scenario)."""
    assert main(["ros", role, name, "--set", "rate_hz=100", "--wait", "1"]) == 2
    assert f"a {kind} scenario cannot be bridged" in _one_error_line(capsys)


def test_a_team_run_refuses_bag(tmp_path, capsys):
    """Was exit 0 with no bag written and nothing said."""
    bag = tmp_path / "bag"
    assert main(["run", "linear-1dof-ring", "--t-final", "0.05", "--no-plots", "--out",
                 str(tmp_path / "o"), "--bag", str(bag)]) == 2
    assert "is a team scenario: leave out --bag" in _one_error_line(capsys)
    assert not bag.exists() and not (tmp_path / "o").exists()


# --- the plant: a dead controller in real time, a second plant ------------------------

class _SilentLink:
    """A link whose controller answered once and then died (its count stops rising)."""

    def __init__(self) -> None:
        self.latencies: dict[int, float] = {}
        self.rejected = 0
        self.received = 1

    def publish_state(self, stamp, q, v, effort) -> None:
        pass

    def latest(self):
        return np.zeros(4)


def test_a_real_time_plant_stops_when_its_controller_dies(monkeypatch):
    """Was: the dead controller's last effort held to t_final, the run written as complete."""
    from coopreach.ros import plant

    monkeypatch.setattr(plant, "REALTIME_STALE_S", 0.05)  # 5 periods: keeps the test short
    sc, label, _ = settings.configure(scenarios.get(NAME), {"rate_hz": 100.0})
    ctrl = plant.RemoteController(sc.closed_loop(label), 0.01, _SilentLink(), lockstep=False,
                                  wait_s=20.0)
    ctrl.reset()
    q = np.zeros(4)
    with pytest.raises(PeerTimeout, match=r"no new command since t = 0 s .* the controller "
                                          r"stopped; the run is not written"):
        for k in range(20):  # 0.2 s of wall time at most
            ctrl.step(k * 0.01, q, q)
    assert ctrl.stale_samples == 6  # t = 0.01 … 0.06: the sixth is > 0.05 s after t = 0


def test_a_second_plant_on_the_domain_is_refused():
    """Was: two plants in one ROS_DOMAIN_ID shared a controller, each taking the other's
    commands (a controller answers a stamp once) without a word."""
    from coopreach.ros.node import RosPlantLink

    link = object.__new__(RosPlantLink)  # no ROS needed: only the graph query is faked
    link._ros = SimpleNamespace(node=SimpleNamespace(count_publishers=lambda topic: 2))
    with pytest.raises(UsageError, match=r"another node \(1\) publishes on /joint_states"):
        link._alone()
    link._ros.node.count_publishers = lambda topic: 1
    link._alone()  # alone: nothing said


# --- bags that another tool (or a hand) wrote --------------------------------------------

def _bag(path: Path, info_text: str | None, positions: list[list[float]]) -> Path:
    pytest.importorskip("rosbags", reason='bags need the ROS 2 extra: pip install '
                                          '"coopreach[ros]"')
    from rosbags import rosbag2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(getattr(Stores, "ROS2_KILTED", Stores.LATEST))
    js, text = "sensor_msgs/msg/JointState", "std_msgs/msg/String"
    T, H = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    names = ["left_joint1", "left_joint2", "right_joint1", "right_joint2"]
    with rosbag2.Writer(path, version=rosbag2.Writer.VERSION_LATEST) as writer:
        if info_text is not None:
            info = writer.add_connection("/coopreach/run_info", text, typestore=store)
            writer.write(info, 0, store.serialize_cdr(store.types[text](data=info_text), text))
        states = writer.add_connection("/joint_states", js, typestore=store)
        for k, pos in enumerate(positions):
            ns = k * 10**7
            msg = store.types[js](header=H(stamp=T(sec=0, nanosec=ns), frame_id=""),
                                  name=names, position=np.array(pos, dtype=float),
                                  velocity=np.zeros(0), effort=np.zeros(0))
            writer.write(states, ns, store.serialize_cdr(msg, js))
    return path


GOOD = [[0.1] * 4, [0.2] * 4]


@pytest.mark.parametrize("info, positions, message", [
    ("5", GOOD, r"holds int JSON, expected an object"),
    ("[1, 2]", GOOD, r"holds list JSON, expected an object"),
    (json.dumps({"scenario": NAME}), [[0.1, 0.2]] * 2,
     r"a joint state with 4 names carries 2 position values"),
    (json.dumps({"scenario": "planar2-shoulders-carry"}), GOOD,
     r"names scenario 'planar2-shoulders-carry', which is not two free arms"),
    (json.dumps({"scenario": "linear-1dof-ring"}), GOOD,
     r"names scenario 'linear-1dof-ring', which is not two free arms"),
])
def test_view_of_a_foreign_bag_is_one_line(tmp_path, capsys, info, positions, message):
    """Were AttributeError / IndexError tracebacks (and, for a team, a shape error about
    'the trajectory' that did not say the bag named the wrong kind of scenario)."""
    bag = _bag(tmp_path / "bag", info, positions)
    assert main(["view", str(bag), "--html", str(tmp_path / "v.html")]) == 2
    assert pytest.importorskip("re").search(message, _one_error_line(capsys))
    assert not (tmp_path / "v.html").exists()


# --- the engine's named spec -------------------------------------------------------------

def _fields():
    compiled = pytest.importorskip("coopreach.sim.compiled")
    if not compiled.available():
        pytest.skip("the compiled loop was not built (no C++ compiler at install)")
    from coopreach.terms import combine

    loop = scenarios.get(NAME).closed_loop()
    system = loop.system
    form = combine([p for t in loop.terms for p in t.primitives(system)], system.nv)
    return compiled, compiled.spec_fields(system, form)


NAN4 = np.full((4, 4), np.nan)


@pytest.mark.parametrize("name, value, message", [
    ("armature", np.full(4, np.nan), r"EngineSpec\.armature: received 4 non-finite"),
    ("armature", np.full(4, -1.0), r"EngineSpec\.armature: received .* rotor inertias >= 0"),
    ("A", NAN4, r"EngineSpec\.A: received 16 non-finite"),
    ("B", np.full((4, 4), np.inf), r"EngineSpec\.B: received 16 non-finite"),
    ("D", NAN4, r"EngineSpec\.D: received 16 non-finite"),
    ("ee_placements", [NAN4, NAN4], r"EngineSpec\.ee_placements\[0\]: received 16 non-finite"),
    ("spring_Kp", None, r"EngineSpec\.spring_Kp\[0\]: received 4 non-finite"),
    ("spring_xd", None, r"EngineSpec\.spring_xd\[0\]: received 2 non-finite"),
    ("gravity_arms", [7, -3], r"EngineSpec\.gravity_arms: received \[7, -3\], expected 0 or 1"),
    ("v_sizes", [0, 0], r"EngineSpec\.v_sizes: received 0 for arm 0, expected at least one"),
    ("v_starts", [0, 0], r"EngineSpec\.v_starts, v_sizes: received arm 1 at 0 \+ 2, which "
                         r"shares velocity 0 with arm 0"),
    ("v_starts", [0, 2**40], r"EngineSpec\.v_starts: received \[0, 1099511627776\]"),
])
def test_a_spec_value_the_engine_would_run_with_is_refused(name, value, message):
    """Were built and run: NaN went on to a 'diverged' run, or (D, gravity_arms, slices
    that overlap) to a run reported as ok."""
    compiled, fields = _fields()
    if value is None:  # one entry per task spring, each non-finite
        value = [np.full_like(np.asarray(x, dtype=float), np.nan) for x in fields[name]]
    fields[name] = value
    with pytest.raises(DimensionError, match=message):
        compiled.new_engine(compiled.engine_spec(**fields))


def test_a_joint_with_a_bad_mass_is_refused():
    compiled, fields = _fields()
    model = scenarios.get(NAME).system.model
    fields["joints"] = compiled.joint_specs(model, model.njoints)  # fresh: not the cached
    joint = fields["joints"][0]
    joint.mass = -1.0
    with pytest.raises(DimensionError, match=r"EngineSpec\.joints\[0\]\.mass: received -1\.0"):
        compiled.new_engine(compiled.engine_spec(**fields))
    joint.mass = float("nan")
    with pytest.raises(DimensionError, match=r"joints\[0\]\.mass.*: received a non-finite"):
        compiled.new_engine(compiled.engine_spec(**fields))


def test_the_scenarios_specs_pass_the_value_check():
    """The check refuses only bad specs: the built-in pair builds and runs."""
    compiled, fields = _fields()
    fast = compiled.new_engine(compiled.engine_spec(**fields))
    run = fast.run_fixed(np.zeros(4), np.zeros(4), 1e-3, 10, 5, 1e-3, 10, True, 1e-9)
    assert run.status is compiled.Status.ok


# --- bad input found before the wait for a peer ------------------------------------------

class _NeverLink(_SilentLink):
    """A link that must not be waited on: the input is bad before any peer matters."""

    def wait_for_peer(self, wait_s: float) -> None:
        raise AssertionError("waited for a controller with bad input")


@pytest.mark.parametrize("params, kwargs, error, message", [
    ({}, dict(dt=0.003), "OptionError", r"the inner step dt = 0\.003 s must divide"),
    ({}, dict(t_final=0.015), "OptionError", r"t_final = 0\.015 s is not a whole number"),
    ({"rate_hz": 1e12}, {}, "BudgetExceeded", r"needs 2\.4e\+14|240,000,000,000,000"),
])
def test_the_plant_refuses_bad_input_before_the_wait(params, kwargs, error, message):
    """Were refused only after the controller was found (DDS discovery, ~1-2 s, and then
    the controller waited 20 s for states that never came)."""
    from coopreach import exceptions
    from coopreach.ros.plant import run_plant

    sc, label, _ = settings.configure(scenarios.get(NAME), {"rate_hz": 100.0, **params})
    args = dict(t_final=60.0 if params else 1.0, lockstep=True, dt_out=0.01)
    args.update(kwargs)
    with pytest.raises(getattr(exceptions, error), match=message):
        run_plant(sc, label, args.pop("t_final"), _NeverLink(), **args)


def test_a_bad_controller_name_is_one_line_before_the_banner(capsys):
    """Was the banner (efforts on //commands) and then the error: two lines."""
    pytest.importorskip("rclpy", reason='the controller needs the ROS 2 extra: pip install '
                                        '"coopreach[ros]"')
    assert main(["ros", "controller", NAME, "--set", "rate_hz=100", "--controller", "",
                 "--wait", "1"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "is not a ROS name" in out.err and len(out.err.splitlines()) == 1


def test_a_bag_that_cannot_be_written_takes_the_new_run_folder_along(tmp_path, monkeypatch,
                                                                     capsys):
    """Was exit 2 with the run folder (and --out) left behind, against the CLI's rule that a
    command failing late removes what it created (probe: --bag /proc/nope as root)."""
    from coopreach.ros import bag as bag_module

    def refuse(path, *args):
        raise PermissionError(1, "Operation not permitted", str(path))

    monkeypatch.setattr(bag_module, "check_bag_path", lambda path: None)  # no rosbags needed
    monkeypatch.setattr(bag_module, "write_bag", refuse)
    out = tmp_path / "o"
    assert main(["run", NAME, "--t-final", "0.05", "--no-plots", "--quiet", "--out", str(out),
                 "--bag", str(tmp_path / "bag")]) == 2
    assert "cannot write the bag" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("spec", [None, {}, "EngineSpec"])
def test_new_engine_of_something_else_is_a_wrong_type(spec):
    """Was pybind11's TypeError ('incompatible constructor arguments ... Invoked with')."""
    from coopreach.exceptions import WrongTypeError

    compiled, _ = _fields()
    with pytest.raises(WrongTypeError, match=r"new_engine: received \w+, expected the "
                                             r"EngineSpec of engine_spec"):
        compiled.new_engine(spec)
