# The ideal-vs-realistic table of docs/noise.md: frontier for 300 s on the course worlds, the
# practice arena and four generated arenas, three starts each, under both noise profiles.
#   python -m tb_explore sweep docs/noise_sweep.yaml --workers 2 --out sweeps/noise
# writes docs/noise_sweep.md (the per-run table holds the map-pose and odometry errors).
worlds:
  - practice
  - ../../shared/gazebo_worlds/mie443_2020_world_1.world
  - ../../shared/gazebo_worlds/mie443_2021_empty.world
  - ../../shared/gazebo_worlds/mie443_2021_practice.world
  - generated_worlds/clutter_31_000.sdf
  - generated_worlds/clutter_31_001.sdf
  - generated_worlds/rooms_31_000.sdf
  - generated_worlds/rooms_31_001.sdf
seeds: [0, 1, 2]
strategies: [frontier]
time_limit: 300
starts: {yaw_step: 40}
params:
  noise.profile: [ideal, realistic]
targets:
  strategy: frontier
  min_coverage_300s: 0.95
  max_false_free: 0.01
report:
  file: noise_sweep.md
  title: "Sensor noise: ideal vs realistic (frontier, 300 s)"
