"""PALM's domains as Gymnasium environments (the optional extra ``palm-framework[gym]``).

Importing this package registers the ``palm/...`` ids (:data:`ENV_IDS`)::

    import gymnasium as gym
    import palm_framework.envs

    env = gym.make("palm/Taxi-v0", render_mode="ansi")

:class:`PalmEnv` builds an env from any registered domain name, a plugin's too.  The core
never imports this package, so it runs without Gymnasium.
"""

from __future__ import annotations

try:
    import gymnasium  # noqa: F401
except ImportError as err:  # pragma: no cover - exercised without the extra only
    raise ImportError(
        "palm_framework.envs needs Gymnasium: pip install 'palm-framework[gym]'"
    ) from err

from palm_framework.envs.env import PalmEnv, resolve_domain, validate_options
from palm_framework.envs.observations import ObservationCodec
from palm_framework.envs.registration import ENV_IDS, GENERIC_ID, EnvId, register_envs

__all__ = [
    "ENV_IDS",
    "GENERIC_ID",
    "EnvId",
    "ObservationCodec",
    "PalmEnv",
    "register_envs",
    "resolve_domain",
    "validate_options",
]

register_envs()
