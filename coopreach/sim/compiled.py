r"""The compiled engine: the one module that imports the extension ``coopreach._fastloop``.

:func:`compile_loop` turns a :class:`~coopreach.closed_loop.ClosedLoop` into the engine's
``FastLoop``: Pinocchio's model rebuilt from the Python model (joint placements, inertias,
armature, gravity, end-point frames) and the controller as the sum of its terms' primitives
(:mod:`coopreach.terms.primitives`):

.. math:: \tau = c - A q - B v - \sum_s J_{i(s)}^T K_{p,s} (x_{i(s)} - x_{d,s}) + \sum g_i(q).

A loop compiles when every term gives primitives and every joint is revolute about x, y or z
(the carrying terms' primitives act on a closed chain: :mod:`coopreach.carry.compiled`);
otherwise :func:`compile_loop` says why, and the run takes the Python reference path (its
info names the terms that kept it there). Tests check both paths agree to 1e-12.
:func:`run_sampled_compiled` runs a digital controller's loop (:mod:`coopreach.sampled`) on
the engine: the controller's terms and the plant's as two ``FastLoop``, one ``SampledRun``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..budget import stiff_message
from ..codegen.generated import attach as attach_dynamics
from ..codegen.generated import model_probe
from ..exceptions import DimensionError, UnknownNameError, WrongTypeError
from ..terms import EnergyBlock, combine
from ..terms.delayed_base import window_rule
from .common import last_interval

try:  # the optional extension (setup.py builds it)
    from .. import _fastloop
except ImportError:  # pragma: no cover - exercised only without a compiler
    _fastloop = None  # type: ignore[assignment]

Status = getattr(_fastloop, "Status", None)
"""How an engine run ended (a Python enum: ``ok``, ``diverged``, ``over_evaluations``,
``over_wall_time``, ``interrupted``, ``stiff``, ``invisible``), the ``status`` of every result
object the engine returns; ``None`` without the engine."""
AXES = {"JointModelRX": "x", "JointModelRY": "y", "JointModelRZ": "z"}
COMPILED_ADAPTIVE_METHODS = ("DOP853", "RK45")
"""Adaptive methods the engine runs itself (:func:`run_adaptive_compiled`); scipy steps the
others with the engine's right-hand side."""


def available() -> bool:
    """True when the compiled engine was built."""
    return _fastloop is not None


def why_not_compiled(loop: Any) -> str | None:
    """Why ``loop`` cannot run on the compiled engine, or ``None`` if it can."""
    if _fastloop is None:
        return "it was not built (no C++ compiler at install)"
    if not hasattr(_fastloop, "EngineSpec"):
        return "this build of the engine predates its named spec (rebuild the extension)"
    prims = _term_primitives(loop)
    slow = [t.describe() for t, ps in prims if ps is None]  # loop.python_only_terms()
    if slow:
        return f"the terms {slow} have no compiled form"
    chain = [t.describe() for t, ps in prims if any(p.closed_chain_only for p in ps)]
    if chain:
        return (f"the terms {chain} compile for the closed chain only (both hands holding one "
                "object: coopreach.sim.simulate_carry)")
    if loop.has_delays and not hasattr(_fastloop.FastLoop, "start_history"):
        return "this build of the engine has no delayed blocks (rebuild the extension)"
    if any(t.signals_size for t in loop.terms) and not hasattr(
            _fastloop.FastLoop, "add_wave"):
        return "this build of the engine has no wave channel (rebuild the extension)"
    energy = [t.describe() for t, ps in prims if any(isinstance(p, EnergyBlock) for p in ps)]
    if energy and not hasattr(_fastloop.FastLoop, "add_energy"):
        return (f"this build of the engine has no energy blocks, which the terms {energy} "
                "need (rebuild the extension)")
    bad = _per_model(loop.system.model)[0]
    if bad:
        return f"it runs revolute joints about x, y or z only, and this model has {bad}"
    return None


def dynamics_of(fast: Any) -> str:
    """The arm dynamics the engine ``fast`` evaluates: ``"generated"`` or ``"pinocchio"``."""
    return "generated" if getattr(fast, "generated", bool)() else "pinocchio"


RECENT_MODELS = 8
"""Models whose joint check and joint specs are kept (:func:`_per_model`)."""
_RECENT: dict[int, tuple[Any, list[str], list[Any] | None]] = {}


def _per_model(model: Any) -> tuple[list[str], list[Any] | None]:
    """The joints of ``model`` the engine cannot run, and its :func:`joint_specs` (or None).

    Kept for the last :data:`RECENT_MODELS` model objects (a sweep's or a batch's runs share
    one): each run of a sweep compiles its own loop on the same model.
    """
    recent = _RECENT.get(id(model))
    if recent is not None and recent[0] is model:
        return recent[1], recent[2]
    bad = sorted({model.joints[j].shortname() for j in range(1, model.njoints)
                  if model.joints[j].shortname() not in AXES})
    specs = None if bad or _fastloop is None else joint_specs(model, model.njoints)
    if len(_RECENT) >= RECENT_MODELS:
        _RECENT.pop(next(iter(_RECENT)))
    _RECENT[id(model)] = (model, bad, specs)
    return bad, specs


def joint_specs(model: Any, stop: int) -> list[Any]:
    """The engine's description of joints 1 … ``stop − 1`` of the pin.Model ``model``.

    Each: parent, revolute axis (x, y or z), placement in the parent (4, 4), the body's mass
    [kg], centre of mass (3,) [m] and rotational inertia at it (3, 3) [kg·m²], name.
    """
    specs = []
    for j in range(1, stop):
        inertia = model.inertias[j]
        specs.append(_fastloop.JointSpec(
            parent=int(model.parents[j]), axis=AXES[model.joints[j].shortname()],
            placement=model.jointPlacements[j].homogeneous, mass=float(inertia.mass),
            lever=np.array(inertia.lever), inertia=np.array(inertia.inertia),
            name=model.names[j]))
    return specs


def _received(value: Any) -> str:
    """A short description of ``value`` for an error message: its shape, or its type."""
    try:
        shape = np.shape(value)
    except (TypeError, ValueError):  # ragged sequences
        return f"a {type(value).__name__} of {len(value)} items"
    if not shape:
        return f"{value!r} ({type(value).__name__})"
    text = "" if isinstance(value, np.ndarray) else repr(value)  # a list: its values
    return f"shape {shape}" if not text or len(text) > 60 else f"{text} (shape {shape})"


def engine_spec(**fields: Any) -> Any:
    """The engine's ``EngineSpec`` with every field given by name.

    Parameters
    ----------
    **fields
        One value per name of ``EngineSpec.FIELDS`` (each field's docstring states its unit
        and shape: ``help(coopreach._fastloop.EngineSpec)``).

    Returns
    -------
    EngineSpec
        The filled spec; :func:`new_engine` builds the ``FastLoop`` from it.

    Raises
    ------
    UnknownNameError
        If a name is not a field of ``EngineSpec``.
    DimensionError
        If a field is missing or its value does not convert (a wrong shape or type).
    """
    return fill_spec(_fastloop.EngineSpec, fields)


def fill_spec(kind: Any, fields: dict[str, Any]) -> Any:
    """A new ``kind`` (the engine's ``EngineSpec`` or ``ChainSpec``), filled by name.

    Every field of ``kind.FIELDS`` is set from ``fields``.

    Raises
    ------
    UnknownNameError
        If a name is not a field of ``kind``.
    DimensionError
        If a field is missing or its value does not convert (a wrong shape or type).
    """
    names, what = tuple(kind.FIELDS), kind.__name__
    unknown = sorted(set(fields) - set(names))
    if unknown:
        raise UnknownNameError(f"{what} has no field {unknown}: its fields are {list(names)}")
    missing = [n for n in names if n not in fields]
    if missing:
        raise DimensionError(f"{what}: the fields {missing} are missing (received "
                             f"{sorted(fields)}); give every field of {list(names)} by name")
    spec = kind()
    for name in names:
        try:
            setattr(spec, name, fields[name])
        except TypeError:
            doc = getattr(kind, name).__doc__
            raise DimensionError(f"{what}.{name}: received {_received(fields[name])}, "
                                 f"expected {doc}") from None
    return spec


def new_engine(spec: Any, *, finite_gains: bool = True) -> Any:
    """The engine (a ``FastLoop``) of an :func:`engine_spec`.

    ``finite_gains=False`` lets the controller's gains (:data:`GAIN_FIELDS`) be non-finite:
    :func:`compile_loop` builds a loop whose gain overflowed (K_d x 1e308) so that its run
    reports the divergence at t = 0, as every run with a non-finite right-hand side does.

    Raises
    ------
    DimensionError
        If a field of ``spec`` has the wrong shape for the others (the engine's own check:
        the message names the field, what it received and what it expected), or a value the
        engine cannot run with (non-finite, negative mass or armature, overlapping arms).
    WrongTypeError
        If ``spec`` is not an ``EngineSpec``.
    """
    if not isinstance(spec, _fastloop.EngineSpec):
        raise WrongTypeError(f"new_engine: received {type(spec).__name__}, expected the "
                             "EngineSpec of engine_spec(**fields); build it with engine_spec")
    try:
        fast = _fastloop.FastLoop(spec)
    except ValueError as exc:
        raise DimensionError(f"the compiled engine's spec: {exc}") from None
    _check_values(spec, finite_gains)  # the shapes are right (the engine's check): the values
    return fast


SPEC_FINITE = ("armature", "A", "B", "c", "D", "ee_placements", "spring_Kp", "spring_xd")
"""The ``EngineSpec`` fields whose entries must all be finite numbers."""
GAIN_FIELDS = ("A", "B", "c", "D", "spring_Kp", "spring_xd")
"""The fields of :data:`SPEC_FINITE` that hold the controller's gains and targets."""


def _check_values(spec: Any, finite_gains: bool = True) -> None:
    """Refuse the values that the engine's shape check lets through.

    Non-finite entries, a negative armature or mass, ``gravity_arms`` other than 0/1, empty
    or overlapping velocity slices (the engine has checked that there is one per arm).

    Raises
    ------
    DimensionError
        Naming the field, what it received and what it expected.
    """
    def refuse(name: str, got: str, expected: str) -> None:
        raise DimensionError(f"the compiled engine's spec: EngineSpec.{name}: received {got}, "
                             f"expected {expected} (set spec.{name})")

    if _values_pass(spec, finite_gains):
        return  # every check below passes (one pass over all the numbers)
    for name in SPEC_FINITE:
        if not finite_gains and name in GAIN_FIELDS:
            continue
        for i, part in enumerate(_parts(getattr(spec, name))):
            bad = np.flatnonzero(~np.isfinite(np.asarray(part, dtype=float)))
            if bad.size:
                where = f"{name}[{i}]" if isinstance(getattr(spec, name), list) else name
                refuse(where, f"{bad.size} non-finite entries (the first at flat index "
                       f"{bad[0]})", "finite numbers only")
    for j, joint in enumerate(spec.joints):
        for part in ("placement", "lever", "inertia", "mass"):
            value = np.asarray(getattr(joint, part), dtype=float)
            if not np.all(np.isfinite(value)):
                refuse(f"joints[{j}].{part}", "a non-finite entry", "finite numbers only")
        if not joint.mass >= 0:
            refuse(f"joints[{j}].mass", f"{joint.mass!r} kg", "a mass >= 0")
    if np.any(np.asarray(spec.armature) < 0):
        refuse("armature", f"{np.asarray(spec.armature).tolist()}", "rotor inertias >= 0")
    if any(g not in (0, 1) for g in spec.gravity_arms):
        refuse("gravity_arms", f"{list(spec.gravity_arms)}", "0 or 1 per arm")
    taken: dict[int, int] = {}
    for arm, (start, size) in enumerate(zip(spec.v_starts, spec.v_sizes, strict=True)):
        if size < 1:
            refuse("v_sizes", f"{size} for arm {arm}", "at least one velocity per arm")
        for k in range(start, start + size):
            if k in taken:
                refuse("v_starts, v_sizes", f"arm {arm} at {start} + {size}, which shares "
                       f"velocity {k} with arm {taken[k]}", "one slice per arm, disjoint")
            taken[k] = arm


def _values_pass(spec: Any, finite_gains: bool) -> bool:
    """Whether every check of :func:`_check_values` passes, in a few numpy calls.

    The entries of every checked field in one array (one finiteness test), the masses, the
    armature and the velocity slices; ``False`` sends :func:`_check_values` through its
    field-by-field checks, which say what failed (sweeps build an engine per run, and the
    checks one field at a time took 45 us of the ~130 us of :func:`compile_loop`).
    """
    arrays = [np.asarray(part, dtype=float).ravel()
              for name in SPEC_FINITE if finite_gains or name not in GAIN_FIELDS
              for part in _parts(getattr(spec, name))]
    joints = spec.joints
    masses = np.array([joint.mass for joint in joints], dtype=float)
    arrays.extend(np.asarray(getattr(joint, part), dtype=float).ravel()
                  for joint in joints for part in ("placement", "lever", "inertia"))
    arrays.append(masses)
    if not np.isfinite(np.concatenate(arrays)).all() or not (masses >= 0).all():
        return False
    if np.any(np.asarray(spec.armature) < 0) or any(g not in (0, 1) for g in spec.gravity_arms):
        return False
    taken: set[int] = set()
    for start, size in zip(spec.v_starts, spec.v_sizes, strict=True):
        span = set(range(start, start + size))
        if size < 1 or span & taken:
            return False
        taken |= span
    return True


def _parts(value: Any) -> list[Any]:
    """A list field's items, or ``[value]`` for an array field."""
    return list(value) if isinstance(value, list) else [value]


def spec_fields(system: Any, form: Any) -> dict[str, Any]:
    """The fields of the engine's ``EngineSpec`` for ``system`` under the controller ``form``.

    ``form`` is the :func:`~coopreach.terms.combine` of the loop's primitives; the result
    goes to :func:`engine_spec` (by name).
    """
    model = system.model
    frames = [model.frames[f] for f in system.ee_frame_ids]
    kept = _per_model(model)[1]
    return dict(
        joints=kept if kept is not None else joint_specs(model, model.njoints),
        gravity=np.array(model.gravity.linear),
        armature=np.array(model.armature), ee_parents=[int(f.parentJoint) for f in frames],
        ee_placements=[f.placement.homogeneous for f in frames],
        v_starts=[sl.start for sl in system.v_slices],
        v_sizes=[sl.stop - sl.start for sl in system.v_slices], task_dim=system.task_dim,
        spring_arms=[s.side for s in form.springs],
        spring_Kp=[np.asarray(s.Kp, dtype=float) for s in form.springs],
        spring_xd=[np.asarray(s.x_d, dtype=float) for s in form.springs],
        A=form.A, B=form.B, c=form.c, D=form.D, gravity_arms=[int(g) for g in form.gravity]
        + [0] * (len(system.v_slices) - len(form.gravity)))


_KEPT_SPECS: weakref.WeakKeyDictionary[Any, tuple[Any, Any, Any]] = weakref.WeakKeyDictionary()
"""Each live loop's ``(probe, combined controller, checked EngineSpec)`` (:func:`compile_loop`);
an entry goes with its loop, which is left untouched (its terms do not change; the probe, the
model's armature and gravity, catches a model changed in place, as the generated dynamics'
cache does)."""
_KEPT_PRIMITIVES: weakref.WeakKeyDictionary[Any, list[tuple[Any, Any]]] = (
    weakref.WeakKeyDictionary())
"""Each live loop's terms with their primitives (:func:`_term_primitives`)."""


def _term_primitives(loop: Any) -> list[tuple[Any, Any]]:
    """``(term, term.primitives(loop.system))`` of each term of ``loop`` (``None``: none).

    Found once per loop: :func:`why_not_compiled` and :func:`compile_loop` both read them,
    for every run of a sweep (13 us a loop for the seed 000 pair's six terms).
    """
    kept = _KEPT_PRIMITIVES.get(loop)
    if kept is None:
        kept = [(t, t.primitives(loop.system)) for t in loop.terms]
        _KEPT_PRIMITIVES[loop] = kept
    return kept


def compile_loop(loop: Any, dynamics: str | None = None, checked: bool = False) -> Any:
    """The compiled twin of ``loop`` (a ``FastLoop``), or ``None`` when it cannot be compiled.

    See :func:`why_not_compiled` for the reason. ``dynamics`` (``"generated"`` or
    ``"pinocchio"``; ``None``: :func:`coopreach.codegen.current_dynamics`) chooses how the
    engine evaluates the arms' kinematics, gravity and ABA (:mod:`coopreach.codegen`).
    ``checked=True``: the caller has just found ``why_not_compiled(loop)`` to be ``None``.

    Each call returns a new engine. A live loop's combined controller and checked
    ``EngineSpec`` are kept (:data:`_KEPT_SPECS`), so compiling it again, as a sweep does for
    every run that reuses its loop (:mod:`coopreach.sweep.reuse`), builds the engine from them.
    """
    if not checked and why_not_compiled(loop) is not None:
        return None
    system = loop.system
    model = system.model
    probe = model_probe(model)
    kept = _KEPT_SPECS.get(loop)
    if kept is not None and kept[0] == probe:  # its spec, checked when it was first built
        _, form, spec = kept
        try:
            fast = _fastloop.FastLoop(spec)
        except ValueError as exc:  # pragma: no cover - the same spec built before
            raise DimensionError(f"the compiled engine's spec: {exc}") from None
    else:
        form = combine([p for _, ps in _term_primitives(loop) for p in ps], system.nv)
        spec = engine_spec(**spec_fields(system, form))
        fast = new_engine(spec, finite_gains=False)
        _KEPT_SPECS[loop] = (probe, form, spec)
    attach_dynamics(fast, system.model, [int(f) for f in system.ee_frame_ids],
                    [(sl.start, sl.stop - sl.start) for sl in system.v_slices], dynamics)
    for i, spring in enumerate(form.springs):
        if np.isfinite(spring.r0):
            fast.set_spring_saturation(i, float(spring.r0))
    if form.coulomb is not None:
        fast.set_coulomb(np.asarray(form.coulomb.f, dtype=float),
                         np.asarray(form.coulomb.eps, dtype=float))
    if form.barrier is not None:
        b = form.barrier
        fast.set_barrier(*(np.asarray(x, dtype=float) for x in (b.lower, b.upper, b.k,
                                                                 b.margin)))
    for img in form.images:
        _add_image(fast, img, system.task_dim)
    for e in form.energies:  # the generated C, called by address (kept alive by e.keep)
        fast.add_energy(int(e.address), *(int(n) for n in e.work), bool(e.uses_x))
    nodes, weights = window_rule() if form.waves else (None, None)
    for w in form.waves:
        fast.add_wave(np.asarray(w.b, dtype=float), np.asarray(w.sign_map, dtype=float),
                      *w.delay_left.arrays(), *w.delay_right.arrays(), nodes, weights)
    for b in form.delayed:
        T0, a, w, phi = b.profile.arrays()
        H = np.zeros((0, 0)) if b.H is None else np.asarray(b.H, dtype=float)
        fast.add_delayed(b.receiver, b.source, {"q": 0, "v": 1}[b.signal],
                         np.asarray(b.G, dtype=float), T0, a, w, phi, bool(b.modulate), H)
    return fast


SAMPLED_CHUNK_S = 0.1
"""Wall time of one engine call of a sampled run [s]: the wall-time budget is checked
between calls (each call is ~10 µs of Python)."""
SAMPLED_FIRST_CHUNK = 64
"""Controller periods of the first call, which times the pace (later calls grow at most
8× a call)."""
RIG_KINDS = {"top": 0, "fixed": 1, "stereo": 2}
"""The engine's numbers for the camera rigs (coopreach/_native/camera.hpp)."""


def _add_image(fast: Any, block: Any, k: int) -> None:
    """Give the engine an image-space spring (its rig's true and believed cameras)."""
    rig = block.rig

    def cams(cs: Any) -> tuple[list[Any], ...]:
        return ([float(c.scale) for c in cs], [np.asarray(c.principal_point) for c in cs],
                [np.asarray(c.image_size, dtype=float) for c in cs],
                [np.asarray(c.rotation) for c in cs], [np.asarray(c.position) for c in cs])

    sc, c, size, R, t = cams(rig.cameras)
    bsc, bc, _, bR, bt = cams(rig.believed)
    fast.add_image(int(block.side), RIG_KINDS[rig.kind], int(k), sc, c, size, R, t, bsc, bc,
                   bR, bt, float(rig.cameras[0].position[2]), float(rig.depth_scale),
                   np.asarray(block.Ks, dtype=float), np.asarray(block.s_d, dtype=float))


def run_many(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any], dt: float,
             every: int, n_out: int, last_dt: float, last_steps: int, rk4: bool,
             blowup: float, threads: int) -> list[Any]:
    """Fixed-step runs of many compiled loops in C++ threads (GIL released).

    One ``FixedRun`` per loop (``filled``, ``status``, ``Q``, ``V``, ``D``).
    """
    return _fastloop.run_many(list(fasts), list(q0s), list(v0s), dt, every, n_out, last_dt,
                              last_steps, rk4, blowup, threads)


def _run_many_adaptive(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                       t_out: Any, method: str, rtol: float, atol: float, blowup: float,
                       max_evaluations: Sequence[int], max_wall_s: Sequence[float],
                       threads: int) -> list[Any]:
    """Adaptive runs (DOP853, RK45) of many undelayed compiled loops in C++ threads.

    Each is the engine's ``run_adaptive`` of its loop (the ``AdaptiveRun`` it returns:
    ``filled``, ``status``, ``t_bad``, ``t_reached``, ``evaluations``, ``Q``, ``V``, …),
    with its own budget: ``max_evaluations[i]`` evaluations and ``max_wall_s[i]`` seconds
    from its start.
    """
    return _fastloop.run_many_adaptive(
        list(fasts), [np.asarray(q, dtype=float) for q in q0s],
        [np.asarray(v, dtype=float) for v in v0s], np.asarray(t_out, dtype=float), method,
        float(rtol), float(atol), float(blowup), [int(m) for m in max_evaluations],
        [float(w) for w in max_wall_s], int(threads))


run_many_adaptive = (_run_many_adaptive if _fastloop is not None
                     and hasattr(_fastloop, "run_many_adaptive") else None)
"""Batched adaptive runs, or ``None`` when this build of the engine has none."""

LANES_ABI = 1
"""The lane functions' signature ``run_lanes_adaptive`` calls (``_fastloop.LANES_ABI``)."""


def lanes_available() -> bool:
    """Whether this build of the engine has the lane runner (``run_lanes_adaptive``)."""
    return getattr(_fastloop, "LANES_ABI", None) == LANES_ABI


def lane_groups(fasts: Sequence[Any]) -> tuple[list[tuple[Any, list[int]]], list[int]]:
    """The runs the lanes take, by model, and the others (one run per call).

    A group: the lane library (:class:`coopreach.codegen.lanes.LaneDynamics`) and the
    indices of the engines with that model's generated dynamics, two runs or more. The rest:
    native Pinocchio engines, lanes off (:func:`coopreach.codegen.lanes.lanes_enabled`), a
    model the lane emitter does not write, a lone run of its model.
    """
    from ..codegen import lanes
    from ..codegen.generated import by_address

    if not lanes.lanes_enabled() or not lanes_available():
        return [], list(range(len(fasts)))
    by_model: dict[int, list[int]] = {}
    rest = []
    for i, fast in enumerate(fasts):
        address = int(fast.generated_address())
        if address:
            by_model.setdefault(address, []).append(i)
        else:
            rest.append(i)
    groups = []
    for address, idx in by_model.items():
        gen = by_address(address)
        lib = (lanes.lane_dynamics(gen.functions, gen.functions["aba"].numel_in(1))
               if len(idx) > 1 and gen is not None and gen.functions is not None else None)
        if lib is None:
            rest.extend(idx)
        else:
            groups.append((lib, idx))
    return groups, sorted(rest)


def run_lanes(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any], t_out: Any,
              method: str, rtol: float, atol: float, blowup: float,
              max_evaluations: Sequence[int], max_wall_s: Sequence[float], threads: int,
              lib: Any = None) -> list[Any]:
    """Adaptive runs of one model's engines, their right-hand sides in SIMD lanes.

    The engine's ``run_lanes_adaptive``: ``lib`` (a
    :class:`~coopreach.codegen.lanes.LaneDynamics`) evaluates the kinematics, gravity and ABA
    of ``lib.width`` runs per call; ``None``: every lane its own engine's dynamics (the
    state machine alone, for the tests). Each run's ``AdaptiveRun`` is what
    :func:`run_many_adaptive` gives for it; ``threads`` lane groups, at most one per
    ``lib.width`` runs.
    """
    width = lib.width if lib is not None else 1
    addresses = ([lib.address(n) for n in ("kinematics", "gravity", "aba", "trig")]
                 if lib is not None else [0, 0, 0, 0])
    groups = max(1, min(int(threads), -(-len(fasts) // width)))
    return _fastloop.run_lanes_adaptive(
        list(fasts), [np.asarray(q, dtype=float) for q in q0s],
        [np.asarray(v, dtype=float) for v in v0s], np.asarray(t_out, dtype=float), method,
        float(rtol), float(atol), float(blowup), [int(m) for m in max_evaluations],
        [float(w) for w in max_wall_s], *addresses, int(width), groups)


def run_lanes_fixed(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any], dt: float,
                    every: int, n_out: int, last_dt: float, last_steps: int, rk4: bool,
                    blowup: float, threads: int, lib: Any = None) -> list[Any]:
    """Fixed-step runs (:func:`run_many`'s) of one model's engines in SIMD lanes.

    The engine's ``run_lanes_fixed``, as :func:`run_lanes` is for adaptive runs: each
    ``FixedRun`` is what :func:`run_many` gives for it.
    """
    width = lib.width if lib is not None else 1
    addresses = ([lib.address(n) for n in ("kinematics", "gravity", "aba", "trig")]
                 if lib is not None else [0, 0, 0, 0])
    groups = max(1, min(int(threads), -(-len(fasts) // width)))
    return _fastloop.run_lanes_fixed(
        list(fasts), [np.asarray(q, dtype=float) for q in q0s],
        [np.asarray(v, dtype=float) for v in v0s], float(dt), int(every), int(n_out),
        float(last_dt), int(last_steps), bool(rk4), float(blowup), *addresses, int(width),
        groups)


EULER_LANES_MIN_NV = 8
"""Fewest joints of a model whose explicit-Euler batches run in the lanes. Engine CPU per
step, lanes / one run per call, 32 runs (2026-12-24, this 2-core machine): seed 000's pair
(nv = 4) 1.12, the planar 4-link pair (8) 0.89, the Panda pair (14) 0.56; RK4 (four
evaluations a step) 0.98, 0.73 and 0.47, so RK4 batches always use them."""


def run_many_lanes(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any], dt: float,
                   every: int, n_out: int, last_dt: float, last_steps: int, rk4: bool,
                   blowup: float, threads: int) -> list[Any]:
    """:func:`run_many`, the runs of one model's generated dynamics in SIMD lanes.

    The same arguments and results, run for run (``tests/test_lanes_fixed.py``): the groups
    of :func:`lane_groups` go to :func:`run_lanes_fixed` (Euler's only for models of
    :data:`EULER_LANES_MIN_NV` joints or more), the rest to :func:`run_many`.
    """
    groups, rest = lane_groups(fasts)
    if not rk4:  # Euler: one evaluation a step, the lanes pay only for larger models
        small = [(lib, idx) for lib, idx in groups if len(v0s[idx[0]]) < EULER_LANES_MIN_NV]
        groups = [g for g in groups if g not in small]
        rest = sorted(rest + [i for _, idx in small for i in idx])
    out: list[Any] = [None] * len(fasts)
    settings = (dt, every, n_out, last_dt, last_steps, rk4, blowup, threads)
    for lib, idx in groups:
        runs = run_lanes_fixed([fasts[i] for i in idx], [q0s[i] for i in idx],
                               [v0s[i] for i in idx], *settings, lib=lib)
        for i, r in zip(idx, runs, strict=True):
            out[i] = r
    if rest:
        runs = run_many([fasts[i] for i in rest], [q0s[i] for i in rest],
                        [v0s[i] for i in rest], *settings)
        for i, r in zip(rest, runs, strict=True):
            out[i] = r
    return out


def run_many_adaptive_lanes(fasts: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                            t_out: Any, method: str, rtol: float, atol: float, blowup: float,
                            max_evaluations: Sequence[int], max_wall_s: Sequence[float],
                            threads: int) -> list[Any]:
    """:func:`run_many_adaptive`, the runs of one model's generated dynamics in SIMD lanes.

    The same arguments and results, run for run (the lanes' arithmetic is the single run's:
    ``tests/test_lanes_batch.py``); the groups of :func:`lane_groups` go to :func:`run_lanes`,
    the rest to :func:`run_many_adaptive`.
    """
    assert run_many_adaptive is not None
    groups, rest = lane_groups(fasts)
    out: list[Any] = [None] * len(fasts)

    def pick(idx: list[int], seq: Sequence[Any]) -> list[Any]:
        return [seq[i] for i in idx]

    for lib, idx in groups:
        runs = run_lanes(pick(idx, fasts), pick(idx, q0s), pick(idx, v0s), t_out, method,
                         rtol, atol, blowup, pick(idx, max_evaluations),
                         pick(idx, max_wall_s), threads, lib)
        for i, r in zip(idx, runs, strict=True):
            out[i] = r
    if rest:
        runs = run_many_adaptive(pick(rest, fasts), pick(rest, q0s), pick(rest, v0s), t_out,
                                 method, rtol, atol, blowup, pick(rest, max_evaluations),
                                 pick(rest, max_wall_s), threads)
        for i, r in zip(rest, runs, strict=True):
            out[i] = r
    return out


def run_fixed_compiled(fast: Any, loop: Any, q: Any, v: Any, t_out: Any, every: int,
                       dt: float, method: str, Q: Any, Vv: Any, D: Any, progress: Any,
                       blowup: float, tau: Any = None, run: Any = None
                       ) -> tuple[int, float | None, str | None]:
    """The fixed-step run in C++, in chunks when progress is reported.

    Returns ``(filled, t_bad, None)`` as the drivers of :mod:`coopreach.sim.reference` do
    (the evaluation budget of a fixed-step run is checked before it starts). A delayed
    loop's engine records its own past and fills ``tau`` (N, nv) at the samples, and its
    wave channels' storage and supply (:meth:`ClosedLoop.record_engine_live
    <coopreach.closed_loop.ClosedLoop.record_engine_live>`), in ``run`` (the run's
    :class:`~coopreach.closed_loop.RunState`, which counts the evaluations; a fresh one when
    ``None``).
    """
    run = loop.start_run() if run is None else run
    last_steps, last_dt = last_interval(t_out, every, dt)
    n_out = len(t_out)
    chunk = max(1, (n_out - 1) // 50) if progress is not None else n_out - 1
    i0, d0 = 0, 0.0
    Q[0], Vv[0], D[0] = q, v, 0.0
    while i0 < n_out - 1:
        i1 = min(i0 + chunk, n_out - 1)
        final = i1 == n_out - 1
        args = (q, v, dt, every, i1 - i0 + 1, last_dt if final else dt,
                last_steps if final else every, method == "rk4", blowup)
        if tau is not None:
            # t restarts at each sample's time, as on the Python path: a constant delay's
            # t − T then meets the past's kink at 0 on the same side
            r = fast.run_fixed_at(float(t_out[i0]), *args,
                                  np.asarray(t_out[i0: i1 + 1], dtype=float))
            tau[i0: i0 + r.filled] = r.tau[:r.filled]
            if r.live.shape[1]:  # the wave channels' storage and supply at the samples
                loop.record_engine_live(i0, r.live[:r.filled], run=run)
        else:
            r = fast.run_fixed(*args)
        filled, Qc, Vc, Dc = r.filled, r.Q, r.V, r.D
        run.n_evaluations += (4 if method == "rk4" else 1) * every * (filled - 1)
        Q[i0 + 1: i0 + filled], Vv[i0 + 1: i0 + filled] = Qc[1:filled], Vc[1:filled]
        D[i0 + 1: i0 + filled] = d0 + Dc[1:filled]
        if filled < i1 - i0 + 1:
            return i0 + filled, float(t_out[i0 + filled]), None
        q, v, d0 = Qc[-1].copy(), Vc[-1].copy(), d0 + float(Dc[-1])
        i0 = i1
        if progress is not None:
            progress(float(t_out[i0]))
    return n_out, None, None


def runs_adaptive(fast: Any, method: str) -> bool:
    """True when the engine ``fast`` runs the adaptive ``method`` itself."""
    return method in COMPILED_ADAPTIVE_METHODS and hasattr(fast, "run_adaptive")


def run_adaptive_compiled(fast: Any, loop: Any, q: Any, v: Any, t_out: Any, method: str,
                          rtol: float, atol: float, Q: Any, Vv: Any, D: Any, progress: Any,
                          budget: Any, blowup: float, breaks: Any = (),
                          max_step: float = np.inf, tau: Any = None, run: Any = None
                          ) -> tuple[int, float | None, str | None]:
    """An adaptive run (``method`` in :data:`COMPILED_ADAPTIVE_METHODS`) in one C++ call.

    Sampled through the method's dense output at ``t_out``. It steps as
    :class:`scipy.integrate.DOP853` or :class:`scipy.integrate.RK45` does (initial step,
    error norm, step-size control, dense output), so it agrees with
    :func:`coopreach.sim.reference.run_adaptive`
    closely, not bitwise. A delayed loop's engine records its own past, restarts at the
    ``breaks``, takes steps of at most ``max_step`` and fills ``tau`` (N, nv) at the
    samples. Returns ``(filled, t_bad, why)`` as the drivers of
    :mod:`coopreach.sim.reference` do; the budget (a :class:`~coopreach.budget.RunBudget`)
    is checked after every step, accepted or rejected, as there, with the stiffness watch
    (:class:`~coopreach.budget.StiffnessWatch`); the engine polls the signals every
    :data:`~coopreach.budget.POLL_S` and raises a SIGTERM's or Ctrl-C's exception. The
    evaluations are counted in ``run`` (a :class:`~coopreach.closed_loop.RunState`; a fresh
    one when ``None``).
    """
    state = loop.start_run() if run is None else run
    wall_left = budget.max_wall_s - (time.monotonic() - budget.start)
    run = fast.run_adaptive(np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                            np.asarray(t_out, dtype=float), method, rtol, atol,
                            float(max_step),
                            np.asarray(breaks, dtype=float), blowup,
                            int(budget.max_evaluations), float(wall_left), progress)
    state.n_evaluations += run.evaluations
    filled = run.filled
    Q[:filled], Vv[:filled], D[:filled] = run.Q[:filled], run.V[:filled], run.D[:filled]
    if tau is not None:
        tau[:filled] = run.tau[:filled]
    if run.status is Status.diverged:
        return filled, float(run.t_bad), None
    if run.status is Status.stiff:  # the engine's stiffness watch (budget.StiffnessWatch)
        return filled, None, stiff_message(method, float(run.t_reached), float(run.h_mean),
                                           float(run.projected), budget.max_evaluations,
                                           float(t_out[-1]))
    if run.status in (Status.over_evaluations, Status.over_wall_time):
        evaluations = run.evaluations if run.status is Status.over_evaluations else 0
        why = budget.check(evaluations, float(run.t_reached))
        return filled, None, why or (f"the run went over its wall-time budget of "
                                     f"{budget.max_wall_s:g} s by t = {run.t_reached:.6g} s")
    return filled, None, None


def why_not_sampled(loop: Any, controller: Any, encoders: Any) -> str | None:
    """Why the sampled run of ``loop`` cannot run on the engine, or ``None`` if it can."""
    why = why_not_compiled(loop)
    if why is not None:
        return why
    if not hasattr(_fastloop, "SampledRun"):
        return "this build of the engine has no sampled run (rebuild the extension)"
    from ..sampled.controller import Encoders, SampledController

    if type(controller).step is not SampledController.step:
        return f"the controller {type(controller).__name__} has its own step"
    if type(encoders).read is not Encoders.read:
        return f"the encoders {type(encoders).__name__} have their own read"
    visual = getattr(controller, "visual", None)
    rigs = [t.camera_rig().describe() for t in loop.terms if t.camera_rig() is not None]
    if visual is not None and any(r != visual.rig.describe() for r in rigs):
        return "the camera pipeline's rig is not the image terms' rig"
    refs = [t.describe() for t in loop.terms for i in (0, 1)
            if t.reference_velocity(i, 0.0) is not None]
    if refs:
        return f"the terms {refs} have a reference velocity (storage w = v − v_ref)"
    return None


def compile_sampled(loop: Any, controller: Any) -> tuple[Any, Any]:
    """The engine's twins of the controller's terms and of the plant's (two ``FastLoop``).

    Call only when :func:`why_not_sampled` is ``None``.
    """
    from ..closed_loop import ClosedLoop

    plant = ClosedLoop(loop.system, [t for t in loop.terms if t.plant], enforce_theorem=False)
    return compile_loop(controller.law), compile_loop(plant)


def run_sampled_compiled(fasts: tuple[Any, Any], controller: Any, encoders: Any, q: Any,
                         v: Any, inner: int, per_out: int, n_samples: int, t_out: Any,
                         Q: Any, Vv: Any, DE: Any, tau: Any, progress: Any, callback: Any,
                         blowup: float, budget: Any = None
                         ) -> tuple[int, float | None, str | None]:
    r"""The sampled run of :func:`coopreach.sampled.simulate_sampled` on the engine.

    The engine's ``SampledRun`` (coopreach/_native/sampled.cpp) repeats the Python driver's
    arithmetic: per sample the encoders (noise drawn here, :meth:`Encoders.draws
    <coopreach.sampled.Encoders.draws>`, and added there), the velocity estimate, the
    controller's torque, clipping, the computation delay and the hold; between samples RK4
    at T_s / ``inner`` on the plant with the dissipation and injected-work integrals. It
    runs in chunks when ``progress`` or ``callback`` is given (they are called at the
    output samples), and in chunks of ~:data:`SAMPLED_CHUNK_S` of wall time in any case,
    between which the wall-time ``budget`` (a :class:`~coopreach.budget.RunBudget`) is
    checked (the engine polls the signals itself). The chunks change no number: the engine
    keeps its state between calls and the noise streams are drawn in order. Fills ``Q``,
    ``Vv`` (N, nv), ``DE`` (N, 2)
    [J] and ``tau`` (N, nv) [N·m] and leaves ``controller`` in the state the Python calls
    would (held and pending torque, filter, counts).

    Returns
    -------
    filled : int
        Output samples filled.
    t_bad : float or None
        End of the period that diverged [s], or ``None``.
    why : str or None
        The budget's message when the wall time ran out, or ``None``.
    """
    ctrl, plant = fasts
    nv = len(v)
    s = _fastloop.SampledSettings()
    s.period, s.inner, s.per_out = float(controller.period), int(inner), int(per_out)
    s.computation_delay = bool(controller.computation_delay)
    s.filter = controller.velocity_filter_hz is not None
    s.alpha, s.resolution, s.blowup = float(controller.alpha), encoders.resolution, blowup
    if controller.effort_limit is not None:
        s.effort = np.asarray(controller.effort_limit, dtype=float)
    visual = controller.visual
    if visual is not None:
        s.frames_every, s.latency = int(controller.frames_every), float(visual.latency)
        s.predict = visual.prediction == "predict"
        frames_every = int(controller.frames_every)
    run = _fastloop.SampledRun(ctrl, plant, s, np.asarray(q, dtype=float),
                               np.asarray(v, dtype=float))
    total = n_samples + 1
    if callback is not None:
        most = per_out
    elif progress is not None:
        most = per_out * max(1, (len(t_out) - 1) // 50)
    else:
        most = total
    chunk = min(most, SAMPLED_FIRST_CHUNK)
    empty = np.zeros((0, nv))
    filled, t_bad, why, k0 = len(t_out), None, None, 0
    while k0 < total:
        k1 = min(k0 + chunk, total)
        started = time.monotonic()
        noise = encoders.draws(k1 - k0, nv)
        pixels = None
        if visual is not None:
            n_frames = len(range(-(-k0 // frames_every) * frames_every, k1, frames_every))
            pixels = visual.draws(n_frames)
        step = run.advance(k0, k1, n_samples, empty if noise is None else noise, Q, Vv, DE,
                           tau, np.zeros((0, 0)) if pixels is None else pixels)
        bad = -1 if step.status is Status.ok else step.sample
        if step.status is Status.invisible:
            state = run.state()  # the frame at sample `bad` missed a point: say which
            x = controller.system.end_points(state.q)
            visual.rig.check_visible(x[0], "left end point", bad * controller.period)
            visual.rig.check_visible(x[1], "right end point", bad * controller.period)
        rows = range(-(-k0 // per_out), min(-(-k1 // per_out), len(t_out)))
        for i in rows:
            if callback is not None:
                callback(float(t_out[i]), Q[i].copy(), Vv[i].copy())
        if progress is not None and len(rows):
            progress(float(t_out[rows[-1]]))
        if bad >= 0:
            filled, t_bad = bad // per_out + 1, (bad + 1) * controller.period
            break
        if budget is not None and k1 < total:
            why = budget.check(0, k1 * controller.period)
            if why is not None:
                filled = min(-(-k1 // per_out), len(t_out))
                break
        # the next chunk: ~SAMPLED_CHUNK_S of wall time at this chunk's pace
        spent = max(time.monotonic() - started, 1e-6)
        chunk = int(min(most, max(1, min(8 * chunk, (k1 - k0) * SAMPLED_CHUNK_S / spent))))
        k0 = k1
    state = run.state()
    controller.restore(held=state.held, pending=state.pending, v_estimate=state.v_estimate,
                       n_steps=int(state.steps),
                       q_prev=state.q_prev if state.has_prev else None,
                       clipped=state.clipped, clipped_samples=int(state.clipped_samples))
    if visual is not None:
        visual.n_frames = int(state.frames)
    return filled, t_bad, why
