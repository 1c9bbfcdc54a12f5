"""The navigation rehearsal as a dm_env task (dm_control's `rl.control.Environment`):
`twin.envs.load(phantom, target, **options)`; see `twin.envs.task` for the action,
observations, reward and episode ends, and `twin.envs.options.Options` for the options."""

from twin.envs.environment import NavigationEnv, load
from twin.envs.policy import AutopilotPolicy

__all__ = ["AutopilotPolicy", "NavigationEnv", "load"]
