#!/usr/bin/env bash
# A few minutes' tour on a fresh machine: set up, run key_to_door with the two
# fixed policies and a short PPO run, then print the leaderboard.
# Results go to $HARNESS_RESULTS (default: ./results of the repository).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
export HARNESS_RESULTS="${HARNESS_RESULTS:-$(pwd)/results}"
harness=.venv/bin/harness
set -x
"$harness" list tasks
"$harness" run --task key_to_door --algo random --seed 0 --set run.eval_episodes=3
"$harness" run --task key_to_door --algo heuristic --seed 0 --set run.eval_episodes=3
"$harness" run --task key_to_door --algo ppo --variant door_opening --set task.reward=opendoor \
  --steps 20000 --set run.eval_episodes=3
"$harness" leaderboard --task key_to_door
