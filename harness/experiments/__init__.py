"""The experiments wing: what is built from runs rather than what runs are.

Above the run layer (:mod:`harness.run`) and the leaderboard (:mod:`leaderboard`, the ground
floor, which gets its tables from here as data):

- :mod:`harness.experiments.sweep`: suites, a grid of runs from one TOML file, their
  follow-ups (evaluations, matches, a report), on local workers or Ray;
- :mod:`harness.experiments.claims`: a suite's thesis claims, checked on the results;
- :mod:`harness.experiments.report`: the results as the leaderboard and the report read
  them (reference runs beside the user's), and the report's assembly.

The command line (:mod:`harness.cli`) only parses and dispatches to these. Nothing in the
plugin API or the run layer imports from here.
"""
