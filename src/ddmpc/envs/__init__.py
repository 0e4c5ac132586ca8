"""Gymnasium environments over the one navigation stack (the ``gym`` extra:
``pip install 'ddmpc[gym]'``).

Importing this package registers:

* ``ddmpc/BARN-v0`` (:class:`~ddmpc.envs.barn.BarnEnv`): the Jackal with its laser in a BARN
  world; ``action_mode`` ``'cmd'`` (velocities) or ``'params'`` (the MPC's weights scale, speed
  limit and safety margin while the :class:`~ddmpc.navigation.Navigator` drives: APPLR's form).
* ``ddmpc/Track-v0`` (:class:`~ddmpc.envs.track.TrackEnv`): a tracking scenario (sine, circle,
  figure eight, the tutorial); ``action_mode`` ``'wheels'`` (wheel speeds) or ``'weights'`` (the
  scenario's MPC weights).

::

    import gymnasium, ddmpc.envs
    env = gymnasium.make("ddmpc/BARN-v0", world=0, plant="kinematic", action_mode="params")
"""

try:
    import gymnasium
except ImportError as exc:       # pragma: no cover - the extra is missing
    raise ImportError("ddmpc.envs needs gymnasium: pip install 'ddmpc[gym]'") from exc

from ddmpc.envs.barn import ACTION_MODES, DEFAULT_PARAMS, BarnEnv, BarnEnvConfig, BarnRewards
from ddmpc.envs.track import TRACK_ACTION_MODES, TrackEnv, TrackEnvConfig, TrackRewards
from ddmpc.envs.worlds import small_world

__all__ = ["ACTION_MODES", "BARN_ID", "BarnEnv", "BarnEnvConfig", "BarnRewards", "DEFAULT_PARAMS", "TRACK_ACTION_MODES",
           "TRACK_ID", "TrackEnv", "TrackEnvConfig", "TrackRewards", "small_world"]

BARN_ID = "ddmpc/BARN-v0"
TRACK_ID = "ddmpc/Track-v0"

for _id, _entry in ((BARN_ID, "ddmpc.envs.barn:BarnEnv"), (TRACK_ID, "ddmpc.envs.track:TrackEnv")):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, disable_env_checker=False)
