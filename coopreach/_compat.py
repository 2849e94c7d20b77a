"""Old import paths of moved modules, kept working with a :class:`DeprecationWarning`.

coopreach's modules moved into one package per family (``coopreach.delay_study`` is now
:mod:`coopreach.studies.delay`, ``coopreach.arm`` is :mod:`coopreach.system.arm`, …). A user's
``import coopreach.delay_study`` or ``from coopreach.arm import Arm`` still works: the finder
installed here answers an old name with the module at its new home (the same module object,
so ``isinstance`` checks and monkeypatches agree) and warns once per name where it moved.
Names that moved out of a package that still exists (``coopreach.sampled.simulate_sampled``)
are served by :func:`moved_attribute` from that package's ``__getattr__``.

Removal: the old names go in the release after next; :data:`MOVED` is the list.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

MOVED: dict[str, str] = {
    "coopreach._argtypes": "coopreach.cli.argtypes",
    "coopreach.sweep_cli": "coopreach.cli.sweep",
    "coopreach._io": "coopreach.files.atomic",
    "coopreach._npz": "coopreach.files.npz",
    "coopreach.trajectory_file": "coopreach.files.trajectory_file",
    "coopreach.arm": "coopreach.system.arm",
    "coopreach.dual_arm": "coopreach.system.dual_arm",
    "coopreach.urdf_guard": "coopreach.model.urdf_guard",
    "coopreach.planar": "coopreach.model.planar",
    "coopreach.mirror": "coopreach.model.mirror",
    "coopreach.history": "coopreach.delays.history",
    "coopreach.delay_boundary": "coopreach.delays.boundary",
    "coopreach.delay_study": "coopreach.studies.delay",
    "coopreach.camera_study": "coopreach.studies.camera",
    "coopreach.robot_study": "coopreach.studies.robots",
    "coopreach.natural_motion_study": "coopreach.studies.natural_motion",
    "coopreach.report": "coopreach.studies.report",
    "coopreach.storage": "coopreach.analysis.storage",
    "coopreach.limits": "coopreach.analysis.limits",
    "coopreach.natural_motion": "coopreach.analysis.natural_motion",
    "coopreach.image_panel": "coopreach.plotting.image_panel",
    "coopreach.mujoco_plant": "coopreach.sim.mujoco_plant",
    "coopreach.sampled.driver": "coopreach.sim.sampled",
    "coopreach.carry.scenarios": "coopreach.scenarios.carry",
    "coopreach.carry.simulate": "coopreach.sim.carry",
    "coopreach.carry.compiled": "coopreach.sim.carry_engine",
}
"""Old module name -> its new home. Modules that became a package of the same name
(``coopreach.cli``, ``model``, ``robots``, ``delays``, ``plotting``, ``results``) need no
entry: the package re-exports the old module's public names."""


def _warn(old: str, new: str, stacklevel: int) -> None:
    warnings.warn(f"{old} moved to {new}; import it from there (the old name will be "
                  "removed in a later release)", DeprecationWarning, stacklevel=stacklevel)


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module at its new home."""

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        """The new module itself (its ``__name__`` and ``__spec__`` stay the new ones)."""
        _warn(spec.name, self.new, stacklevel=3)
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module at the new home is already executed."""


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the names of :data:`MOVED`, and nothing else."""

    def find_spec(self, fullname: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        """A spec whose loader returns the moved module, for an old name."""
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def moved_attribute(package: str, name: str, homes: dict[str, str]) -> object:
    """A name that moved out of ``package`` to the module ``homes[name]``, with a warning.

    A submodule of ``package`` that moved (an entry of :data:`MOVED`) is served too.

    Raises
    ------
    AttributeError
        ``name`` never was in ``package``.
    """
    if f"{package}.{name}" in MOVED:  # a submodule that moved (coopreach.carry.scenarios)
        return importlib.import_module(f"{package}.{name}")
    home = homes.get(name)
    if home is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    _warn(f"{package}.{name}", f"{home}.{name}", stacklevel=4)
    return getattr(importlib.import_module(home), name)


def install() -> None:
    """Put the finder on ``sys.meta_path`` once (after the standard finders)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
