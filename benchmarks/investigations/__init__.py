"""Dated investigation scripts, frozen beside their notes in docs/notes/ (README.md here).

A package only so that the two pieces tests pin (``volleyball_diagnose.make_env_fn``,
``dne_elites.replay``) and the scripts' imports of each other go by name."""
