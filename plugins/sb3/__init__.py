"""Stable-Baselines3 glue shared by the SB3 algorithm plugins (``ppo``, ``dqn``).

A support package, not a plugin (it registers nothing): :mod:`.vec` is the
parameter-sharing VecEnv, :mod:`.base` the :class:`~plugins.sb3.base.SB3Algorithm`
base class and the callback that connects SB3's loop to the runner,
:mod:`.selfplay` the SB3 side of self-play. The core (``harness/``) imports
none of it, so it can be read and tested without SB3.
"""
