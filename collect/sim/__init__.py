"""The MuJoCo scenes, registered by name: ``make_scene("icub_tool", cfg)``.

:mod:`.arena` builds what both share (options, light, floor, table, repaint, contact pairs),
:mod:`.base` what both do once compiled (checked stepping, state branching, the camera);
:mod:`.icub_tool` is experiment 1's scene, :mod:`.fetch_sort` experiment 2's.
"""

from mindseye.collect.sim import fetch_sort, icub_tool  # noqa: F401  (registers the scenes)
from mindseye.collect.sim.base import SCENE_CLASSES, ArmScene, Pose, make_scene

__all__ = ["SCENE_CLASSES", "ArmScene", "Pose", "make_scene"]
