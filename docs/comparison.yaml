# The strategy comparison of docs/comparison.md: random-walk against frontier on the bundled
# worlds and the course worlds, 5 seeds, each seed's start turned 40 deg further.
#   python -m tb_explore sweep docs/comparison.yaml --workers 2 --out sweeps/comparison
# writes docs/comparison.md and its figures (docs/comparison_coverage*.png); a rerun into the
# same --out folder reuses the runs that already finished with the same definition.
worlds:
  - maze
  - practice
  - ../../shared/gazebo_worlds/mie443_2020_world_1.world
  - ../../shared/gazebo_worlds/mie443_2021_empty.world
  - ../../shared/gazebo_worlds/mie443_2021_practice.world
seeds: [0, 1, 2, 3, 4]
strategies: [random-walk, frontier]
time_limit: 900
starts: {yaw_step: 40}  # [deg] frontier is deterministic for a given start
targets:
  strategy: frontier
  min_coverage_300s: 0.95
  min_coverage_end: 0.98
  min_key_share: 0.90
  max_linear_speed: 0.255  # [m/s] the contest's 0.25 m/s + 2 %
  max_angular_speed: 0.534  # [rad/s]
  max_linear_speed_near: 0.102  # [m/s] the slow speed 0.1 m/s + 2 %
  max_false_free: 0.01
  beats: random-walk
report:
  file: comparison.md
  title: "Strategy comparison: random-walk vs frontier"
