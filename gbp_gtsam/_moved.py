"""Module paths that moved in 0.2 (the application cut into stages), kept importable for one
minor version with a ``DeprecationWarning``.

``import gbp_gtsam.scenarios.run`` (an old path) gives a stand-in module whose attributes are
those of the new module (``gbp_gtsam.scenarios.runs``); reading one warns, naming the
new path. Classes and functions are the new module's own objects, so ``isinstance`` checks
and pickles are unaffected. :data:`MOVED` is the one table of old and new paths; the finder
is installed when :mod:`gbp_gtsam` is imported. (``gbp_gtsam.scenarios.world`` is now the map
stage's package; its old class ``World`` is read from there with the same warning.)
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from typing import Any

#: old module path -> new module path
MOVED: dict[str, str] = {
    "gbp_gtsam.experiments": "gbp_gtsam.scenarios.studies",
    "gbp_gtsam.sweep": "gbp_gtsam.scenarios.studies.sweep",
    "gbp_gtsam.runtime.coordinator": "gbp_gtsam.runtime.network",
    "gbp_gtsam.scenarios.params": "gbp_gtsam.scenarios.config.params",
    "gbp_gtsam.scenarios.presets": "gbp_gtsam.scenarios.config.presets",
    "gbp_gtsam.scenarios.maps": "gbp_gtsam.scenarios.world",
    # maps.py lived in the world package from the cut into stages until its split
    "gbp_gtsam.scenarios.world.maps": "gbp_gtsam.scenarios.world",
    "gbp_gtsam.scenarios.planners": "gbp_gtsam.scenarios.world.planners",
    "gbp_gtsam.scenarios.planners.base": "gbp_gtsam.scenarios.world.planners.base",
    "gbp_gtsam.scenarios.planners.lanes": "gbp_gtsam.scenarios.world.planners.lanes",
    "gbp_gtsam.scenarios.planners.offset": "gbp_gtsam.scenarios.world.planners.offset",
    "gbp_gtsam.scenarios.planners.rrt_star": "gbp_gtsam.scenarios.world.planners.rrt_star",
    "gbp_gtsam.scenarios.planners.straight": "gbp_gtsam.scenarios.world.planners.straight",
    "gbp_gtsam.scenarios.planner_config": "gbp_gtsam.scenarios.planning.config",
    "gbp_gtsam.scenarios.robots": "gbp_gtsam.scenarios.planning.robots",
    "gbp_gtsam.scenarios.links": "gbp_gtsam.scenarios.planning.links",
    "gbp_gtsam.scenarios.team_engine": "gbp_gtsam.scenarios.planning.batched",
    "gbp_gtsam.scenarios.joint_graph": "gbp_gtsam.scenarios.planning.joint",
    "gbp_gtsam.scenarios.simulator": "gbp_gtsam.scenarios.simulation.simulator",
    "gbp_gtsam.scenarios.motion": "gbp_gtsam.scenarios.simulation.motion",
    "gbp_gtsam.scenarios.guard": "gbp_gtsam.scenarios.simulation.guard",
    "gbp_gtsam.scenarios.recording": "gbp_gtsam.scenarios.simulation.recording",
    "gbp_gtsam.scenarios.orca": "gbp_gtsam.scenarios.simulation.orca",
    "gbp_gtsam.scenarios.run": "gbp_gtsam.scenarios.runs",
    "gbp_gtsam.scenarios.metrics": "gbp_gtsam.scenarios.runs.metrics",
    "gbp_gtsam.scenarios.flow": "gbp_gtsam.scenarios.runs.flow",
    "gbp_gtsam.scenarios.frozen": "gbp_gtsam.scenarios.studies.frozen",
}

#: (old module path, name) -> the module the name is read from instead of the old path's
#: new module (a name whose behaviour now comes from a composer above the new module)
MOVED_NAMES: dict[tuple[str, str], str] = {
    # the run with its plots and viewer: the runs stage no longer draws them
    ("gbp_gtsam.scenarios.run", "run_scenario"): "gbp_gtsam.app",
    ("gbp_gtsam.scenarios.run", "write_results"): "gbp_gtsam.app",
    ("gbp_gtsam.scenarios.flow", "write_flow"): "gbp_gtsam.app",
}


class _MovedModule(types.ModuleType):
    """The stand-in at an old path: every attribute read is the new module's, with a warning."""

    def __init__(self, old: str, new: str) -> None:
        super().__init__(old, f"moved to {new}")
        self.__dict__["_new"] = new

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        new = MOVED_NAMES.get((self.__name__, name), self.__dict__["_new"])
        warnings.warn(
            f"{self.__name__} moved to {new} (the old path works until gbp_gtsam 0.3)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(new), name)

    def __dir__(self) -> list[str]:
        return dir(importlib.import_module(self.__dict__["_new"]))


class _Loader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        return _MovedModule(spec.name, MOVED[spec.name])

    def exec_module(self, module: types.ModuleType) -> None:
        # a moved package keeps its old submodules importable (they are in MOVED too)
        if any(old.startswith(module.__name__ + ".") for old in MOVED):
            module.__path__ = []


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: Any = None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Loader())


def install() -> None:
    """Put the finder of old paths first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
