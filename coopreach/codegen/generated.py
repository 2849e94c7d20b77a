r"""Generated dynamics for the compiled engine: choose, build, cache and hand over.

The engine evaluates, at every right-hand side, each arm's kinematics (the end frames'
placements and Jacobians), the gravity when a term compensates it, and ABA. With
``dynamics="generated"`` (the default where a C compiler is present) these come from C
generated from :mod:`coopreach.codegen.symbolic` (CasADi SX over the model's numbers),
compiled at first use with ``cc -O3`` (no ``-march``: the cache may be shared by
machines of one architecture) and cached on disk by the hash of the expressions
(:func:`coopreach.sym.codegen.evaluator`, under ``$XDG_CACHE_HOME/coopreach/dynamics``);
the engine calls the three functions by address (``FastLoop.set_generated``): kinematics,
gravity and ABA as :mod:`coopreach.codegen.lanes` writes them again from the same
instruction lists (the same operations, so the same bits, 40 % faster for the Panda pair's
ABA), or CasADi's own C when that library cannot be built. With
``dynamics="pinocchio"`` the engine runs native Pinocchio, the reference the tests compare
against. The choice comes from, first to last: :func:`use_dynamics` (a context manager), the
environment variable ``COOPREACH_DYNAMICS``, the default ``"generated"``.

A machine without a compiler (or ``COOPREACH_ENERGY_C=0``), or an engine built before the
hook, falls back to native Pinocchio with one notice (a :mod:`logging` warning, once per
process and reason).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import logging
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import OptionError
from .joints import SUPPORTED

if TYPE_CHECKING:  # CasADi is imported at the first generation only: `import coopreach`
    from ..sym.codegen import Evaluator  # stays light

log = logging.getLogger(__name__)

DYNAMICS = ("generated", "pinocchio")
"""The engine's dynamics: generated C, or native Pinocchio."""
ABI = 2
"""The generated functions' signatures (:mod:`.symbolic`) the engine must call
(``_fastloop.GENERATED_DYNAMICS_ABI``)."""
FOLDER = "dynamics"
"""The cache's sub-folder (under :func:`coopreach.sym.codegen.cache_root`)."""
_CHOICE: contextvars.ContextVar[str | None] = contextvars.ContextVar("dynamics", default=None)
_BUILT: dict[str, GeneratedDynamics | None] = {}
_NOTED: set[str] = set()
_RECENT: dict[int, tuple[Any, tuple[Any, ...], str]] = {}
RECENT_MODELS = 16
"""Model objects whose :func:`model_key` is remembered, by identity (the object is kept, so
its id is not reused) and with its armature and gravity: hashing all of a model's numbers
costs ~0.2 ms, 3 % of a 60 s run of seed 000. coopreach copies a model before changing its
joints or inertias (``scale_mass``, ``with_armature``); a model whose placements or inertias
are changed in place keeps, in this process, the dynamics of its first run."""


def check_dynamics(name: Any) -> str:
    """``name`` if it is one of :data:`DYNAMICS`, else an :class:`OptionError`."""
    if not isinstance(name, str) or name not in DYNAMICS:
        raise OptionError(f"dynamics is {name!r}; expected one of {list(DYNAMICS)} "
                          "(generated C, or native Pinocchio); give one of those names")
    return str(name)


def current_dynamics() -> str:
    """The dynamics the engine uses now.

    From :func:`use_dynamics`, else ``COOPREACH_DYNAMICS``, else ``"generated"``.
    """
    chosen = _CHOICE.get()
    if chosen is not None:
        return chosen
    env = os.environ.get("COOPREACH_DYNAMICS")
    if env:
        try:
            return check_dynamics(env)
        except OptionError as exc:
            raise OptionError(f"COOPREACH_DYNAMICS: {exc}; set it to one of them, or unset "
                              "it for the default 'generated'") from None
    return "generated"


@contextlib.contextmanager
def use_dynamics(name: str) -> Iterator[None]:
    """Within the block, the engines compiled use the dynamics ``name`` (:data:`DYNAMICS`).

    Examples
    --------
    >>> from coopreach.codegen import use_dynamics
    >>> with use_dynamics("pinocchio"):
    ...     pass  # sc.simulate(...) here runs native Pinocchio
    """
    token = _CHOICE.set(check_dynamics(name))
    try:
        yield
    finally:
        _CHOICE.reset(token)


@dataclass
class GeneratedDynamics:
    """A model's three compiled functions (:mod:`coopreach.codegen.symbolic`).

    Attributes
    ----------
    evaluator : coopreach.sym.codegen.Evaluator
        The loaded library (kept alive as long as an engine calls it: the engine holds this
        object).
    frames : list of int
        The end frames (ids in the model's frames).
    """

    evaluator: Evaluator
    frames: list[int]
    functions: dict[str, Any] | None = None
    """The SX functions (:func:`coopreach.codegen.symbolic.dynamics_functions`): what the
    lanes' emitter (:mod:`coopreach.codegen.lanes`) writes again as C for L runs per call."""

    plain: Any = None
    """The lane library (:class:`coopreach.codegen.lanes.LaneDynamics`) whose scalar
    kinematics, gravity and ABA the engine's one-run path calls in place of CasADi's C (the
    same operations in the same order, so the same bits; written over local variables,
    which the compiler keeps in registers: the Panda pair's ABA 670 -> 402 ns measured), or
    ``None`` (CasADi's C)."""

    def address(self, name: str) -> tuple[int, list[int]]:
        """The function ``name``'s address and its four work sizes."""
        if self.plain is not None and name in self.plain.symbols and name != "trig":
            f = self.evaluator.functions[name]
            return self.plain.casadi_address(name), [f.n_in(), f.n_out(), 1, 1]
        d = self.evaluator.direct[name]
        return d.address, [int(n) for n in d.work]


def model_probe(model: Any) -> tuple[bytes, bytes]:
    """The model's armature and gravity as bytes.

    What coopreach changes in a model object it keeps: the caches of a model's dynamics and
    of a loop's engine spec compare it.
    """
    return (np.asarray(model.armature).tobytes(), np.asarray(model.gravity.linear).tobytes())


def model_key(model: Any, frames: list[int], arms: list[tuple[int, int]]) -> str:
    """A hash of what the generated dynamics of ``model`` read.

    The joints, placements, inertias, armature and gravity, the end frames (parents and
    placements) and the arms' velocity ranges.
    """
    h = hashlib.sha256(repr(arms).encode())
    for f in frames:
        h.update(f"{model.frames[f].parentJoint}".encode())
        h.update(np.asarray(model.frames[f].placement.homogeneous).tobytes())
    for j in range(1, model.njoints):
        jm = model.joints[j]
        h.update(jm.shortname().encode())
        if jm.shortname() in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            h.update(np.asarray(jm.extract().axis, dtype=float).tobytes())
        h.update(f"{model.parents[j]}|{jm.idx_q}|{jm.idx_v}".encode())
        h.update(np.asarray(model.jointPlacements[j].homogeneous).tobytes())
        h.update(np.asarray(model.inertias[j].matrix()).tobytes())
    h.update(np.asarray(model.armature, dtype=float).tobytes())
    h.update(np.asarray(model.gravity.linear, dtype=float).tobytes())
    return h.hexdigest()[:20]


def why_not_generated(model: Any) -> str | None:
    """Why ``model`` has no generated dynamics, or ``None`` when it can have them."""
    bad = sorted({model.joints[j].shortname() for j in range(1, model.njoints)
                  if model.joints[j].shortname() not in SUPPORTED})
    if bad:
        return f"its joints {bad} are not revolute or prismatic"
    from ..sym import codegen

    if codegen.compiler() is None:
        why = ("COOPREACH_ENERGY_C=0" if os.environ.get("COOPREACH_ENERGY_C") == "0"
               else f"no C compiler ({os.environ.get('CC') or 'cc'} is not on PATH)")
        return why
    return None


def _notice(why: str) -> None:
    if why not in _NOTED:
        _NOTED.add(why)
        log.warning("coopreach: native Pinocchio dynamics, not generated C: %s", why)


def generated_dynamics(model: Any, frames: list[int], arms: list[tuple[int, int]]
                       ) -> GeneratedDynamics | None:
    """The compiled dynamics of ``model`` (built, or loaded from the caches), or ``None``.

    ``frames``: the end frames (ids in ``model.frames``); ``arms``: each arm's
    ``(start, size)`` of velocity indices
    (:func:`coopreach.codegen.symbolic.dynamics_functions`).

    ``None`` (with one notice per reason) when :func:`why_not_generated` gives a reason or
    the compilation fails. The first build of a model prints one progress line to stderr.
    """
    frames = [int(f) for f in frames]
    arms = [(int(a), int(b)) for a, b in arms]
    probe = (frames, arms, *model_probe(model))
    recent = _RECENT.get(id(model))
    if recent is not None and recent[0] is model and recent[1] == probe:
        key = recent[2]  # the same model object as a recent call (a sweep's, a batch's)
    else:
        key = model_key(model, frames, arms)
        if len(_RECENT) >= RECENT_MODELS:
            _RECENT.pop(next(iter(_RECENT)))
        _RECENT[id(model)] = (model, probe, key)
    if key in _BUILT:
        return _BUILT[key]
    why = why_not_generated(model)
    if why is not None:
        _notice(why)
        return None  # not remembered: a compiler may appear (CC, PATH) in this process
    from ..sym import codegen
    from .symbolic import dynamics_functions

    functions = dynamics_functions(model, frames, arms)
    cc = codegen.compiler()
    stem = f"cr_{codegen.expression_hash(functions, cc)}"
    if not (codegen.cache_root() / FOLDER / f"{stem}.so").exists():
        print(f"coopreach: compiling the generated dynamics of a {model.nv}-joint model "
              f"(once; cached in {codegen.cache_root() / FOLDER})", file=sys.stderr,
              flush=True)
    ev = codegen.evaluator(functions, folder=FOLDER)
    if ev.backend != "C":
        _notice(ev.note)
        out = None
    else:
        from .lanes import lane_dynamics

        out = GeneratedDynamics(ev, frames, functions,
                                lane_dynamics(functions, functions["aba"].numel_in(1)))
    _BUILT[key] = out
    return out


def by_address(address: int) -> GeneratedDynamics | None:
    """The generated dynamics whose kinematics are at ``address``, or ``None``.

    ``address``: an engine's ``generated_address()``; among those built in this process.
    """
    if address:
        for gen in _BUILT.values():
            if gen is not None and gen.address("kinematics")[0] == address:
                return gen
    return None


def attach(fast: Any, model: Any, frames: list[int], arms: list[tuple[int, int]],
           dynamics: str | None = None) -> GeneratedDynamics | None:
    """Give the engine ``fast`` the generated dynamics of ``model`` when they are chosen.

    Returns the :class:`GeneratedDynamics` attached (keep it as long as ``fast`` runs), or
    ``None`` when the engine runs native Pinocchio (``dynamics="pinocchio"``, or the
    fall-back with its notice).
    """
    chosen = check_dynamics(dynamics) if dynamics is not None else current_dynamics()
    if chosen == "pinocchio":
        return None
    if getattr(sys.modules.get(type(fast).__module__), "GENERATED_DYNAMICS_ABI", None) != ABI:
        _notice(f"this build of the engine has no generated dynamics of version {ABI} "
                "(rebuild the extension)")
        return None
    gen = generated_dynamics(model, frames, arms)
    if gen is None:
        return None
    try:
        fast.set_generated(*gen.address("kinematics"), *gen.address("gravity"),
                           *gen.address("aba"), *gen.address("energies"), len(gen.frames))
    except ValueError as exc:  # an engine built when they took two arms only (N-arm teams)
        _notice(f"this build of the engine refuses them ({exc}); rebuild the extension")
        return None
    return gen
