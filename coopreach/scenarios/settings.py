r"""The settable parameters of a run: one table for sweep files and ``coopreach run --set``.

:data:`PARAMETERS` names every scenario parameter with its meaning and unit (a sweep varies
them; ``--set`` fixes them), :data:`RUN_SETTINGS` the options of :meth:`Scenario.simulate
<coopreach.scenarios.Scenario.simulate>` (a sweep's ``[run]`` table). :func:`check_value`
and :func:`check_run_setting` check and normalise one value, :func:`check_together` the
combinations, and :func:`configure` turns checked values into the scenario to simulate.
:func:`parse_assignments` reads ``NAME=VALUE`` texts as the command line gives them.

>>> from coopreach import scenarios
>>> from coopreach.scenarios import settings
>>> sc, coupling, t_final = settings.configure(
...     scenarios.get("planar2-shared-base"), {"lam": 0.3, "Kd": [2.0, 1.0]})
>>> sc.lam, sc.Kd.tolist()
(0.3, [2.0, 1.0])

Every error is a :class:`~coopreach.exceptions.CoopreachError` whose message names what was
received and what is expected; the sweep re-raises it as a
:class:`~coopreach.exceptions.SweepError`, the command line exits with status 2.
"""

from __future__ import annotations

import difflib
import math
import re
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
import tomllib

from ..camera.feedback import PREDICTIONS
from ..camera.rig import RIGS
from ..codegen.generated import DYNAMICS
from ..exceptions import OptionError, UnknownNameError
from ..files.strict_json import MAX_DEPTH, MAX_SHOWN, cut, shown, text_depth
from ..sim.common import METHODS
from ..team.graph import GRAPHS
from . import registry
from .registry import COUPLINGS, DELAYED_COUPLINGS, SATURATIONS, Scenario

DELAY_PROFILES = ("constant", "sine", "jitter")
"""Delay profiles of the coupling signal: T₀, T₀ + a sin ωt, or seeded jitter."""


@dataclass(frozen=True)
class Parameter:
    """One settable parameter: its meaning and the plain range check of its values.

    Attributes
    ----------
    name : str
        The name in sweep files and on ``--set``.
    meaning : str
        What it sets, with its unit.
    kind : str
        ``"number"``, ``"gain"`` (a number or a list of diagonal entries), ``"choice"``,
        ``"int"``, ``"bool"``, ``"friction"`` (``"urdf"``, a number or a list, each >= 0),
        ``"joints"`` (a number or a list, each >= 0) or ``"weights"`` (a non-empty list of
        numbers, each within ``bound``).
    bound : str
        ``""`` (any finite number), ``"> 0"``, ``">= 0"``, ``"> -1"`` or ``"in [0, 1)"``;
        every number also lies within ±:data:`MAX_MAGNITUDE`.
    why : str
        Why the bound holds, for the message.
    choices : tuple of str
        The values of a ``"choice"``.
    """

    name: str
    meaning: str
    kind: str = "number"
    bound: str = ""
    why: str = ""
    choices: tuple[str, ...] = ()


_GAIN_NOTE = "a number k (k I) or a list of diagonal entries"
_TABLE = (
    Parameter("Kp", f"stiffness of both arms: task K_p [N/m] (reaching law) or joint K_p "
                    f"[N·m/rad] (joint law), {_GAIN_NOTE}", "gain"),
    Parameter("Kd", f"joint damping K_d of both arms [N·m·s/rad], {_GAIN_NOTE}", "gain"),
    Parameter("Kd_scale", "factor on the scenario's joint damping Kd of both arms [-]"),
    Parameter("lam", "coupling gain λ: λ_LR = λ_RL = λ I [-]"),
    Parameter("Lambda", "Λ of the output coupling y = q̇ + Λ q: Λ I [1/s]"),
    Parameter("coupling", f"coupling label, one of {', '.join(COUPLINGS)}, or across a "
              f"delay {', '.join(DELAYED_COUPLINGS)}", "choice",
              choices=COUPLINGS + DELAYED_COUPLINGS),
    Parameter("left_mass_scale", "factor > 0 on every left link's mass and inertia [-]",
              bound="> 0", why="it multiplies every link's mass and inertia"),
    Parameter("right_mass_scale", "factor > 0 on every right link's mass and inertia [-]",
              bound="> 0", why="it multiplies every link's mass and inertia"),
    Parameter("q0_perturbation", "standard deviation σ >= 0 of a seeded normal offset added "
                                 "to every joint of both start postures [rad]",
              bound=">= 0", why="a standard deviation"),
    Parameter("x_d_x", "target x, world frame [m] (reaching law)"),
    Parameter("x_d_y", "target y, world frame [m] (reaching law)"),
    Parameter("x_d_z", "target z, world frame [m] (spatial scenarios, reaching law)"),
    Parameter("t_final", "duration > 0 of each run [s]", bound="> 0",
              why="a duration in seconds"),
    Parameter("Kp_right", f"stiffness of the right arm only (default: Kp), {_GAIN_NOTE} "
                          "[N/m or N·m/rad]", "gain"),
    Parameter("Kd_right", f"joint damping of the right arm only (default: Kd), {_GAIN_NOTE} "
                          "[N·m·s/rad]", "gain"),
    Parameter("delay", "delay T₀ >= 0 of the coupling signal both ways: sets delay_left and "
                       "delay_right [s]", bound=">= 0", why="a delay in seconds"),
    Parameter("delay_left", "delay T₀ >= 0 of the coupling signal received by the left arm "
                            "(T_RL) [s]", bound=">= 0", why="a delay in seconds"),
    Parameter("delay_right", "delay T₀ >= 0 of the coupling signal received by the right arm "
                             "(T_LR) [s]", bound=">= 0", why="a delay in seconds"),
    Parameter("delay_profile", f"delay profile, one of {', '.join(DELAY_PROFILES)}",
              "choice", choices=DELAY_PROFILES),
    Parameter("delay_amplitude", "amplitude a >= 0 of the sine and jitter profiles [s]",
              bound=">= 0", why="an amplitude in seconds"),
    Parameter("delay_omega", "frequency ω >= 0 of the sine profile [rad/s]", bound=">= 0",
              why="a frequency"),
    Parameter("delay_rate_max", "bound on |Ṫ| of the jitter profile, in [0, 1) [-]",
              bound="in [0, 1)", why="a delay grows slower than time"),
    Parameter("delay_seed", "seed (integer >= 0) of the jitter profile", "int"),
    Parameter("delay_modulation", "scale the delayed velocity received by √(1 − Ṫ), true or "
                                  "false", "bool"),
    Parameter("n_arms", "number N of arms of a team scenario (tag team; linear-1dof-ring: "
                        "3 <= N <= 12)", "int"),
    Parameter("Kc", "gain k_c of every edge's coupling of a team scenario (tag team): "
                    "stiffness [N·m/rad] of a spring edge", bound="> 0",
              why="a coupling stiffness"),
    Parameter("Dc", "gain D_c of every damper or output edge of a team scenario (tag team) "
                    f"[N·m·s/rad], {_GAIN_NOTE}", "gain"),
    Parameter("graph", f"coupling graph of a team scenario (tag team), one of "
                       f"{', '.join(GRAPHS)}", "choice", choices=GRAPHS),
    Parameter("edge_weights", "weights w_ij > 0 of a team scenario's edges (tag team), a "
                              "list of one number per edge in the graph's edge order: ring "
                              "0-1, 1-2, …, (N−1)-0; path 0-1, 1-2, …; star 0-1, 0-2, …; "
                              "complete 0-1, 0-2, …, 1-2, … (each edge's gain is w_ij Kc or "
                              "w_ij Dc) [-]", "weights", bound="> 0",
              why="an edge of weight 0 is no edge: leave it out of the graph"),
    Parameter("joint_damping", "viscous joint friction b of the plant [N·m·s/rad]: \"urdf\" "
                               "(its <dynamics damping>), a number, or a list of n (each joint) "
                               "or 2n (left, right) numbers >= 0", "friction"),
    Parameter("joint_friction", "Coulomb joint friction f of the plant [N·m], f tanh(v/ε): "
                                "\"urdf\" (its <dynamics friction>), a number, or a list of n "
                                "or 2n numbers >= 0", "friction"),
    Parameter("armature", "motor armature I_a of the plant, added to M's diagonal [kg·m²]: a "
                          "number, or a list of n (each joint) or 2n (left, right) numbers "
                          ">= 0", "joints"),
    Parameter("task_force_max", "largest force F_max of the saturated task spring "
                                "(saturate=spring) [N]", bound="> 0",
              why="a force bound"),
    Parameter("joint_limit_barrier", "stiffness k >= 0 at the onset of a barrier at every "
                                     "joint's URDF limits, infinite at the limit [N·m/rad]; "
                                     "0: none", bound=">= 0", why="a stiffness"),
    Parameter("joint_limit_margin_rad", "band δ > 0 next to each limit the barrier acts in "
                                        "[rad]", bound="> 0", why="a width"),
    Parameter("rate_hz", "rate 1/T_s of a digital controller with zero-order hold [Hz]; 0: "
                         "continuous control; T_s must divide dt_out", bound=">= 0",
              why="a rate"),
    Parameter("computation_delay", "the digital controller applies each torque one sample "
                                   "late, true or false", "bool"),
    Parameter("encoder_resolution_rad", "encoder resolution δ >= 0 of the digital controller "
                                        "[rad]; 0: exact", bound=">= 0",
              why="a resolution is a step size"),
    Parameter("encoder_noise_rad", "standard deviation σ >= 0 of seeded encoder noise [rad]",
              bound=">= 0", why="a standard deviation"),
    Parameter("encoder_seed", "seed (integer >= 0) of the encoder noise", "int"),
    Parameter("velocity_filter_hz", "cut-off f_c >= 0 of the filtered backward difference "
                                    "that estimates v from the encoders [Hz]; 0: measured v",
              bound=">= 0", why="a frequency"),
    Parameter("saturate", f"torque saturation, one of {', '.join(SATURATIONS)} (clip: the "
                          "digital controller's command at the URDF effort limits, as drives "
                          "do; spring: the task spring's force at task_force_max)", "choice",
              choices=SATURATIONS),
    Parameter("camera", "what sees the end points and the target: none (the encoders), top "
                        "(planar), fixed (an RGB-D camera) or stereo (spatial)", "choice",
              choices=("none", *RIGS)),
    Parameter("camera_rotation_error_deg", "calibration error of the camera's rotation about "
                                           "its optical axis [deg]"),
    Parameter("camera_scale_error", "calibration error of the focal length, f̂/f − 1 [-], "
                                    "> −1", bound="> -1",
              why="the believed focal length (1 + e) f is positive"),
    Parameter("camera_center_error_px", "calibration error of the principal point, both "
                                        "axes [px]"),
    Parameter("camera_rate_hz", "frame rate of the digital controller's camera [Hz]; 0: a "
                                "frame every controller sample", bound=">= 0", why="a rate"),
    Parameter("camera_latency_s", "time from a frame's exposure to its arrival [s]",
              bound=">= 0", why="a latency"),
    Parameter("pixel_noise_px", "standard deviation σ >= 0 of seeded pixel noise [px]",
              bound=">= 0", why="a standard deviation"),
    Parameter("camera_seed", "seed (integer >= 0) of the pixel noise", "int"),
    Parameter("camera_prediction", "between frames: hold the last frame, or predict it from "
                                   "the encoders", "choice", choices=PREDICTIONS),
)
SPECS: dict[str, Parameter] = {p.name: p for p in _TABLE}
"""Every settable parameter by name, with its check (:class:`Parameter`)."""
PARAMETERS: dict[str, str] = {p.name: p.meaning for p in _TABLE}
"""The settable parameters, with their meaning and unit, in their documented order."""
RUN_SETTINGS: dict[str, str] = {
    "enforce_theorem": "true: a violated gain condition of the theorem is an error; false: "
                       "run anyway and record proof_applies = false",
    "method": f"integration method, one of {', '.join(METHODS)}",
    "rtol": "relative tolerance > 0 of the adaptive methods [-]",
    "atol": "absolute tolerance > 0 of the adaptive methods [-]",
    "dt_out": "output sampling period > 0 [s]",
    "dynamics": "the compiled engine's arm dynamics: generated (generated C, the default) or "
                "pinocchio (native Pinocchio)",
}
"""Options of :meth:`Scenario.simulate`: ``--set`` names, and a sweep's ``[run]`` keys."""
EXCLUSIVE = (("Kd", "Kd_scale", "Kd_scale multiplies the scenario's Kd"),
             ("Kd_right", "Kd_scale", "Kd_scale multiplies the scenario's Kd of both arms"),
             ("delay", "delay_left", "delay sets delay_left and delay_right"),
             ("delay", "delay_right", "delay sets delay_left and delay_right"))
"""Pairs of parameters that cannot be given together, and why."""
TEAM_ONLY = ("n_arms", "Kc", "Dc", "graph", "edge_weights")
"""Parameters that only a team scenario (tag ``"team"``) takes."""


def did_you_mean(name: str, valid: Sequence[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest valid name, or ``""``."""
    close = difflib.get_close_matches(name, valid, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def random_stream(seed: int, sample: int, name: str) -> np.random.Generator:
    """The random stream of ``name`` in sample ``sample``: ``default_rng([seed, sample, crc])``.

    ``crc`` is the CRC-32 of ``name``, so every parameter draws from its own stream.
    """
    return np.random.default_rng([seed, sample, zlib.crc32(name.encode())])


MAX_MAGNITUDE = 1e12
"""Largest size ``|x|`` of a number given to a parameter or run setting.

Far beyond any physical quantity of these arms in SI units (a stiffness of 1e9 N/m is
already stiff enough to stall the integrator); larger values only overflow double
precision in the products of the checks and the dynamics (1e308 × 10 = inf), which showed
as RuntimeWarnings and failures far from the value's name.
"""
MAX_SEED = 2**63 - 1
"""Largest seed (``*_seed``, a sweep's ``[sweep] seed``): what a signed 64-bit integer holds."""


def check_number(name: str, value: Any, where: str) -> float:
    """``value`` as a finite float; :class:`OptionError` naming ``name`` and ``where``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OptionError(f"{name} in {where} must be a number; received {shown(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond 1.8e308
        raise OptionError(f"{name} in {where} must lie within ±{MAX_MAGNITUDE:g}; received "
                          f"{shown(value)}") from None
    if not math.isfinite(x):
        raise OptionError(f"{name} in {where} must be finite; received {shown(value)}")
    if abs(x) > MAX_MAGNITUDE:
        raise OptionError(f"{name} in {where} must lie within ±{MAX_MAGNITUDE:g} (larger "
                          "values are beyond any physical quantity of the arms and overflow "
                          f"double precision); received {shown(value)}")
    return x


def check_value(name: str, value: Any, where: str) -> Any:
    """One value of parameter ``name``, checked and normalised.

    Parameters
    ----------
    name : str
        A key of :data:`PARAMETERS`.
    value :
        The value as TOML reads it.
    where : str
        Where it was given, for the message (``"[grid] lam"``, ``"--set lam=0.3"``).

    Returns
    -------
    float, list of float, str, int or bool
        By the parameter's kind (:class:`Parameter`).

    Raises
    ------
    UnknownNameError
        ``name`` is not a parameter (the message lists them).
    OptionError
        The value has the wrong type or lies outside its range.
    """
    if name not in SPECS:
        raise UnknownNameError(f"unknown parameter {shown(name)} in {where}"
                               f"{did_you_mean(str(name)[:MAX_SHOWN], list(SPECS))}; valid: "
                               f"{', '.join(SPECS)}")
    p = SPECS[name]
    if p.kind == "choice":
        if not isinstance(value, str) or value not in p.choices:
            plural = {"coupling": "couplings", "saturate": "saturations",
                      "camera": "cameras", "camera_prediction": "choices",
                      "graph": "graphs"}.get(name, "profiles")
            raise OptionError(f"{name} {shown(value)} in {where} is unknown; {plural}: "
                              f"{', '.join(p.choices)}")
        return value
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise OptionError(f"{name} in {where} must be true or false; received {shown(value)}")
        return value
    if p.kind == "friction":
        return _friction_value(name, value, where)
    if p.kind == "joints":
        return _friction_value(name, value, where, urdf=False, why="an inertia")
    if p.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
            raise OptionError(f"{name} in {where} must be an integer >= 0 and <= 2**63 - 1; "
                              f"received {shown(value)}")
        return value
    if p.kind == "weights":
        if not isinstance(value, (list, tuple)) or not value:
            raise OptionError(f"{name} in {where} must be a list of numbers > 0, one per edge "
                              f"of the graph in its edge order (e.g. [1, 2, 0.5] for a ring of "
                              f"3); received {shown(value)}")
        out = [check_number(name, v, where) for v in value]
        bad = [v for v in out if not _in_bound(v, p.bound)]
        if bad:
            raise OptionError(f"{name} must be > 0 each ({p.why}); received {shown(value)} "
                              f"in {where}")
        return out
    if p.kind == "gain" and isinstance(value, (list, tuple)):
        if not value:
            raise OptionError(f"{name} in {where} is an empty list; give a number or the "
                              "diagonal entries, e.g. [40, 40]")
        return [check_number(name, v, where) for v in value]
    x = check_number(name, value, where)
    if not _in_bound(x, p.bound):
        raise OptionError(f"{name} must be {p.bound} ({p.why}); received {shown(value)} in {where}")
    return x


def check_recorded(recorded: Any, where: str) -> dict[str, Any]:
    """The parameter values a trajectory file records, checked as ``--set`` checks them.

    ``recorded`` is ``info["settings"]`` as read from the file (:func:`parse_assignments`
    wrote it); every name must be a parameter or a run setting and every value pass
    :func:`check_value` / :func:`check_run_setting`, since a file may have been altered.

    Returns
    -------
    dict
        The parameters (run settings left out), checked and normalised.

    Raises
    ------
    OptionError
        ``recorded`` is not a table, or a value has the wrong type or range.
    UnknownNameError
        A name that is neither a parameter nor a run setting.
    """
    if not isinstance(recorded, Mapping):
        raise OptionError(f"{where} records its settings as {shown(recorded)}, expected a "
                          "table of NAME: VALUE as coopreach run writes it; write the file "
                          "again with coopreach run")
    out: dict[str, Any] = {}
    for name, value in recorded.items():
        if name in RUN_SETTINGS:
            check_run_setting(name, value, where)
        else:
            out[name] = check_value(name, value, f"{where} (settings)")
    return out


def _friction_value(name: str, value: Any, where: str, urdf: bool = True,
                    why: str = "a friction removes energy") -> Any:
    """``"urdf"`` (if ``urdf``), a number >= 0 or a non-empty list of numbers >= 0."""
    if isinstance(value, str):
        if not urdf:
            raise OptionError(f"{name} {shown(value)} in {where} is not a number; give a number or "
                              "a list of numbers >= 0 (one per joint)")
        if value != "urdf":
            raise OptionError(f"{name} {shown(value)} in {where} is unknown; give \"urdf\", a "
                              "number or a list of numbers >= 0")
        return value
    values = value if isinstance(value, (list, tuple)) else [value]
    if not values:
        raise OptionError(f"{name} in {where} is an empty list; give \"urdf\", a number or one "
                          "number per joint")
    out = [check_number(name, v, where) for v in values]
    if min(out) < 0:
        raise OptionError(f"{name} must be >= 0 ({why}); received {shown(value)} in {where}")
    return out if isinstance(value, (list, tuple)) else out[0]


SAMPLED = ("computation_delay", "encoder_resolution_rad", "encoder_noise_rad", "encoder_seed",
           "velocity_filter_hz", "camera_rate_hz", "camera_latency_s", "pixel_noise_px",
           "camera_prediction")
"""Parameters of the digital controller: they need ``rate_hz`` > 0."""


def _in_bound(x: float, bound: str) -> bool:
    return {"": True, "> 0": x > 0, ">= 0": x >= 0, "> -1": x > -1,
            "in [0, 1)": 0 <= x < 1}[bound]


def check_run_setting(name: str, value: Any, where: str) -> Any:
    """One value of the run setting ``name`` (a key of :data:`RUN_SETTINGS`), checked.

    Raises
    ------
    UnknownNameError
        ``name`` is not a run setting.
    OptionError
        ``enforce_theorem`` not a bool, an unknown method or dynamics, a tolerance or
        period <= 0.
    """
    if name not in RUN_SETTINGS:
        raise UnknownNameError(f"unknown run setting {shown(name)} in {where}"
                               f"{did_you_mean(str(name)[:MAX_SHOWN], list(RUN_SETTINGS))}; "
                               "valid: "
                               f"{', '.join(RUN_SETTINGS)}")
    if name == "enforce_theorem":
        if not isinstance(value, bool):
            raise OptionError(f"{where} enforce_theorem must be true or false; received "
                              f"{shown(value)}")
        return value
    if name == "dynamics":
        if not isinstance(value, str) or value not in DYNAMICS:
            raise OptionError(f"{where} dynamics must be one of {', '.join(DYNAMICS)}; "
                              f"received {shown(value)}")
        return value
    if name == "method":
        if not isinstance(value, str) or value not in METHODS:
            raise OptionError(f"{where} method must be one of {', '.join(METHODS)}; "
                              f"received {shown(value)}")
        return value
    x = check_number(name, value, where)
    if x <= 0:
        raise OptionError(f"{where} {name} must be > 0; received {x!r}")
    return x


def check_together(names: Iterable[str], base: Scenario) -> None:
    """Refuse parameters that exclude each other, or do not apply to ``base``.

    Raises
    ------
    OptionError
        Two of :data:`EXCLUSIVE` together; ``x_d_z`` on a planar target; ``x_d_*`` on a
        scenario of the joint law (it has no task target); a parameter of the digital
        controller (:data:`SAMPLED`) without ``rate_hz``.
    """
    given = set(names)
    team_only = sorted(n for n in given if n in TEAM_ONLY)
    if team_only:
        raise OptionError(f"{', '.join(team_only)} set a team of arms (scenarios tagged team: "
                          f"{', '.join(registry.names('team'))}); scenario {base.name!r} is a "
                          "pair")
    for a, b, why in EXCLUSIVE:
        if a in given and b in given:
            raise OptionError(f"give {a} or {b}, not both ({why})")
    sampled = sorted(n for n in given if n in SAMPLED)
    if sampled and "rate_hz" not in given and not base.rate_hz:
        raise OptionError(f"{', '.join(sampled)} set the digital controller, which runs only "
                          f"with rate_hz > 0; scenario {base.name!r} is continuous: add "
                          "rate_hz (e.g. rate_hz=1000)")
    targets = sorted(n for n in given if n.startswith("x_d_"))
    if targets and base.law != "reaching":
        raise OptionError(f"{', '.join(targets)} set the task target x_d of the reaching "
                          f"law; scenario {base.name!r} uses the {base.law!r} law, which "
                          "has none (its target is q_d)")
    if "x_d_z" in given and len(base.x_d) < 3:
        raise OptionError(f"x_d_z needs a spatial target; scenario {base.name!r} has a "
                          f"{len(base.x_d)}-D target (use x_d_x, x_d_y)")


TRANSLATED = ("Kp", "Kd", "Kp_right", "Kd_right", "t_final")
"""Parameters named like a :class:`Scenario` field whose value is translated, not copied:
the gains become arrays (and ``Kp``/``Kd`` set the right arm's too), ``t_final`` is the
run's duration (:func:`configure`)."""
STRUCTURAL = ("name", "description", "source", "arms", "build_system", "x_d", "q0_left",
              "q0_right", "sign_map", "default_coupling", "robot", "question", "law", "q_d")
"""The :class:`Scenario` fields that are not settable parameters: what the scenario is (its
arms, names, law, sign map) and what derived parameters set (``x_d`` by ``x_d_x``…,
``q0_left``/``q0_right`` by ``q0_perturbation``). Every other field of :class:`Scenario` is
declared once, in :data:`_TABLE`, from which ``--set``, the sweep files and
``coopreach list --parameters`` are derived (``tests/test_scenario_registry.py`` keeps the
two in step)."""
_SCENARIO_FIELDS = {f.name for f in fields(Scenario)}
_FIELDS = tuple(p.name for p in _TABLE if p.name in _SCENARIO_FIELDS
                and p.name not in TRANSLATED)
"""The parameters copied as they are into the :class:`Scenario` field of their name."""


def scenario_overrides(base: Scenario, values: Mapping[str, Any], *, seed: int = 0,
                       sample: int = 0) -> dict[str, Any]:
    """The :class:`Scenario` fields that checked parameter ``values`` replace in ``base``.

    ``Kp``/``Kd`` set both arms (and ``Kp_right``/``Kd_right`` the right one), ``Kd_scale``
    multiplies the scenario's damping, ``delay`` sets both delays, ``x_d_*`` one coordinate
    of the target. ``q0_perturbation`` σ adds σ z to the start postures, z drawn from
    ``random_stream(seed, sample, "q0")``; ``coupling`` and ``t_final`` are not fields
    (see :func:`configure`).
    """
    p = values
    o: dict[str, Any] = {name: p[name] for name in _FIELDS if name in p}
    if "delay" in p:
        o["delay_left"] = o["delay_right"] = p["delay"]
    for name in ("Kp", "Kd"):
        if name in p:
            o[name] = np.asarray(p[name], dtype=float)
            if getattr(base, f"{name}_right") is not None:
                o[f"{name}_right"] = o[name]
    if "Kd_scale" in p:
        o["Kd"] = p["Kd_scale"] * np.asarray(base.Kd, dtype=float)
        if base.Kd_right is not None:
            o["Kd_right"] = p["Kd_scale"] * np.asarray(base.Kd_right, dtype=float)
    for name in ("Kp_right", "Kd_right"):
        if name in p:
            o[name] = np.asarray(p[name], dtype=float)
    if any(f"x_d_{c}" in p for c in "xyz"):
        x_d = np.array(base.x_d, dtype=float)
        for i, c in enumerate("xyz"):
            if f"x_d_{c}" in p:
                x_d[i] = p[f"x_d_{c}"]
        o["x_d"] = x_d
    if p.get("q0_perturbation"):
        n_l, n_r = len(base.q0_left), len(base.q0_right)
        z = random_stream(seed, sample, "q0").standard_normal(n_l + n_r)
        o["q0_left"] = np.asarray(base.q0_left, dtype=float) + p["q0_perturbation"] * z[:n_l]
        o["q0_right"] = np.asarray(base.q0_right, dtype=float) + p["q0_perturbation"] * z[n_l:]
    return o


def configure(base: Scenario, values: Mapping[str, Any], *, t_final: float | None = None,
              seed: int = 0, sample: int = 0) -> tuple[Scenario, str, float]:
    """``(scenario, coupling, t_final)`` of ``base`` with the checked parameter ``values``.

    The one translation used by :meth:`SweepSpec.setup <coopreach.sweep.SweepSpec.setup>`
    and ``coopreach run --set``: :func:`scenario_overrides` applied to ``base``, the
    ``coupling`` label (default: the scenario's) and the duration [s] (``values`` first,
    then ``t_final``, then the scenario's).
    """
    sc = replace(base, **scenario_overrides(base, values, seed=seed, sample=sample))
    duration = values.get("t_final", base.t_final if t_final is None else t_final)
    return sc, values.get("coupling", base.default_coupling), float(duration)


_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+-]*")
_FORM = "NAME=VALUE, e.g. --set lam=0.3 or --set Kd=[2,1]"


def parse_value(text: str, where: str) -> Any:
    """A value as TOML reads ``v = TEXT``; an unparseable bare word is a string.

    Raises
    ------
    OptionError
        ``text`` is empty or neither a TOML value nor a bare word.
    """
    if text_depth(text) > MAX_DEPTH:
        raise OptionError(f"the value of {where} nests lists more than "
                          f"{MAX_DEPTH} deep; a value is a number, a string or a flat list "
                          "like [40, 40]")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.fullmatch(text.strip()):
            return text.strip()
    except ValueError:  # tomllib reads an integer of over 4 300 digits with int()
        raise OptionError(f"cannot read the value {shown(text)} of {where}: an integer of "
                          f"more than 4300 digits; give a number within ±{MAX_MAGNITUDE:g}"
                          ) from None
    except RecursionError:
        raise OptionError(f"cannot read the value {shown(text)} of {where}: nested too "
                          "deeply; give a number, a string or a flat list like [40, 40]"
                          ) from None
    raise OptionError(f"cannot read the value {shown(text)} of {where}; expected a TOML value: a "
                      "number, a list like [40, 40], true or false, or a string")


def parse_assignments(texts: Sequence[str], option: str = "--set") -> dict[str, Any]:
    """``NAME=VALUE`` texts as ``{name: value}`` in their order, each checked.

    Names are those of :data:`PARAMETERS` and :data:`RUN_SETTINGS`; values are read by
    :func:`parse_value` and checked by :func:`check_value` or :func:`check_run_setting`.

    Raises
    ------
    OptionError
        A text without ``=``, a name given twice, an unreadable or out-of-range value.
    UnknownNameError
        An unknown name (with the closest one, and the valid names).
    """
    out: dict[str, Any] = {}
    texts_of: dict[str, str] = {}
    valid = [*PARAMETERS, *RUN_SETTINGS]
    for text in texts:
        name, eq, raw = text.partition("=")
        name = name.strip()
        where = f"{option} {cut(text)}"
        if not eq or not name:
            raise OptionError(f"{option} {shown(text)} is not of the form {_FORM}")
        if name not in valid:
            raise UnknownNameError(f"unknown parameter {shown(name)} in {where}"
                                   f"{did_you_mean(name[:MAX_SHOWN], valid)}; settable: "
                                   f"{', '.join(valid)}")
        if name in out:
            raise OptionError(f"{name} is set twice ({option} {cut(texts_of[name])} and "
                              f"{option} {cut(text)}); give it once")
        value = parse_value(raw.strip(), where)
        out[name] = (check_value(name, value, where) if name in PARAMETERS
                     else check_run_setting(name, value, option))
        texts_of[name] = text
    return out


def get(name: str, **overrides: Any) -> Any:
    """``coopreach.scenarios.get``: build the scenario ``name``; keywords set what it runs.

    A keyword is a field of the scenario (``lam=0.3``, ``delay_left=0.05``, ``x_d=[...]``:
    the value replaces the field as given) or one of the ``--set`` names that are not
    fields (``delay``, ``Kd_scale``, ``x_d_x``/``x_d_y``/``x_d_z``, ``q0_perturbation``,
    ``coupling``): those are checked and translated exactly as ``coopreach run --set`` does
    (:func:`coopreach.scenarios.settings.configure`), e.g. ``delay=0.05`` sets both delays
    and ``coupling="velocity"`` the default coupling.

    Returns
    -------
    Scenario or CarryScenario
        By the scenario's tag (:func:`~.registry.tags`).

    Raises
    ------
    ScenarioError
        Unknown name (a ``LookupError``; the message lists the registered ones).
    WrongTypeError
        ``name`` is not a str.
    UnknownNameError
        A keyword that is neither a field nor a ``--set`` name (the message lists both).
    OptionError
        A ``--set`` name with a bad value, or two that exclude each other.
    """
    sc = registry.get(name)
    if not overrides:
        return sc
    names = [f.name for f in fields(sc)]
    settable = [p for p in PARAMETERS if p not in names and p not in TEAM_ONLY] if isinstance(
        sc, Scenario) else []
    unknown = [k for k in overrides if k not in names and k not in settable]
    if unknown:
        raise UnknownNameError(
            f"scenario {name!r} has no field or --set name {unknown[0]!r}"
            f"{did_you_mean(unknown[0], names + settable)}; --set names: "
            f"{', '.join(settable) or 'none'}; fields: {', '.join(names)}")
    sc = replace(sc, **{k: v for k, v in overrides.items() if k in names})
    given = {k: _plain(v) for k, v in overrides.items() if k in settable}
    if not given:
        return sc
    where = f"scenarios.get({name!r})"
    checked = {k: check_value(k, v, f"{where} {k}") for k, v in given.items()}
    check_together([*checked, *(k for k in overrides if k in PARAMETERS)], sc)
    sc, coupling, _ = configure(sc, checked)
    return replace(sc, default_coupling=coupling) if "coupling" in checked else sc


def _plain(value: Any) -> Any:
    """numpy arrays and scalars as the lists and numbers ``--set`` values are."""
    return value.tolist() if isinstance(value, (np.ndarray, np.generic)) else value
