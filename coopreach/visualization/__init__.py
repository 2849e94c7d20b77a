"""Optional meshcat viewer of a dual arm: live display, replay, and self-contained HTML.

The scene is a pure function of the stacked configuration: :func:`frame_transforms` maps
``q`` to the 4×4 world transform of every meshcat path (tested without a browser), and
every way of showing it (a live :class:`Viewer`, :class:`LiveView` during a simulation,
:func:`export_html`, :func:`notebook_html`) sends those transforms through meshcat's path
tree, e.g. ``vis["robot/left/link1_0"]``. meshcat is imported only inside the functions
that draw; without it they raise :class:`~coopreach.exceptions.OptionalDependencyError`
naming ``pip install "coopreach[viz]"`` and the rest of coopreach is unaffected.

Nothing here needs the network: the HTML inlines meshcat's own ``main.min.js`` and the
live server listens on 127.0.0.1 only.

One concept per module, dependencies pointing down the list:

- ``_common``: the meshcat import guard, :data:`SIDES`, :data:`PARTS`, :class:`ViewerInputError`
- ``frames``: :func:`frame_transforms`, :func:`reference_configuration`
- ``carried``: the object of a carrying run, :class:`CarriedBody`, :func:`carried_run`
- ``motion``: :class:`Motion`, :func:`as_motion`, :func:`resolve_system`
- ``camera``: :func:`arm_reach`, :func:`scene_box`, :class:`CameraPlacement`,
  :func:`camera_placement`
- ``frustums``: a scenario's cameras as frustums, true and as calibrated
- ``drawing``: sending geometry, triads, target, paths and camera to a visualizer
- ``html``: :func:`scene_html`, :func:`export_html`, :func:`notebook_html`
- ``server``: :class:`LocalServer`
- ``live``: :class:`Viewer`, :func:`replay`, :class:`LiveView`
- ``team``: a team of N arms, each in its own colour: :func:`team_scene_html`,
  :func:`export_team_html`, :func:`draw_team`
"""

# ``X as X``: also reachable as before but outside __all__: the constants, and two private
# helpers the tests use (``_meshcat``, the import guard; ``_kinematics``, the cache per system).
from ._common import PARTS, ViewerInputError
from ._common import SIDES as SIDES
from ._common import VIZ_INSTALL as VIZ_INSTALL
from ._common import WITHOUT_FRAMES as WITHOUT_FRAMES
from ._common import _meshcat as _meshcat
from .camera import CAMERA_MARGIN as CAMERA_MARGIN
from .camera import FIELD_OF_VIEW_DEG as FIELD_OF_VIEW_DEG
from .camera import VIEW_DIRECTION_3D as VIEW_DIRECTION_3D
from .camera import CameraPlacement, arm_reach, camera_placement, scene_box
from .camera import body_points as body_points
from .camera import robot_view as robot_view
from .carried import OBJECT_PATH as OBJECT_PATH
from .carried import CarriedBody, CarriedRun, carried_body, carried_run
from .drawing import ARM_RGBA as ARM_RGBA
from .drawing import PATH_COLORS as PATH_COLORS
from .drawing import TARGET_COLOR as TARGET_COLOR
from .frames import _kinematics as _kinematics
from .frames import frame_transforms, reference_configuration
from .frustums import FRUSTUM_COLORS as FRUSTUM_COLORS
from .frustums import draw_frustums
from .html import export_html, notebook_html, scene_html
from .live import LiveView, Viewer, replay
from .motion import Motion, as_motion, resolve_system
from .server import LOCALHOST as LOCALHOST
from .server import LocalServer
from .team import TEAM_PARTS as TEAM_PARTS
from .team import (
    TeamMotion,
    draw_team,
    export_team_html,
    serve_team,
    team_colors,
    team_frame_transforms,
    team_motion,
    team_scene_html,
)

__all__ = [
    "PARTS",
    "CameraPlacement",
    "CarriedBody",
    "CarriedRun",
    "LiveView",
    "LocalServer",
    "Motion",
    "TeamMotion",
    "Viewer",
    "ViewerInputError",
    "arm_reach",
    "as_motion",
    "camera_placement",
    "carried_body",
    "carried_run",
    "draw_frustums",
    "draw_team",
    "export_html",
    "export_team_html",
    "frame_transforms",
    "notebook_html",
    "reference_configuration",
    "replay",
    "resolve_system",
    "scene_box",
    "scene_html",
    "serve_team",
    "team_colors",
    "team_frame_transforms",
    "team_motion",
    "team_scene_html",
]
