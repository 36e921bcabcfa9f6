# The strategy comparison of docs/comparison_generated.md: random-walk against frontier on
# the generated worlds in docs/generated_worlds (python -m tb_explore worlds generate: kinds
# clutter, maze, open, rooms with seeds 31 and 777; narrow with seeds 500 and 501), one seed each.
#   python -m tb_explore sweep docs/comparison_generated.yaml --workers 2 --out sweeps/comparison_generated
# writes docs/comparison_generated.md and its figures (docs/comparison_generated_coverage*.png).
worlds:
  - generated_worlds/clutter_31_000.sdf
  - generated_worlds/clutter_31_001.sdf
  - generated_worlds/clutter_777_000.sdf
  - generated_worlds/maze_31_000.sdf
  - generated_worlds/maze_31_001.sdf
  - generated_worlds/maze_777_000.sdf
  - generated_worlds/open_31_000.sdf
  - generated_worlds/open_31_001.sdf
  - generated_worlds/open_777_000.sdf
  - generated_worlds/rooms_31_000.sdf
  - generated_worlds/rooms_31_001.sdf
  - generated_worlds/rooms_777_000.sdf
  # narrow arenas: four rooms joined by doors 0.40-0.60 m wide (2-12 cm a side for the base)
  - generated_worlds/narrow_500_000.sdf
  - generated_worlds/narrow_500_001.sdf
  - generated_worlds/narrow_500_002.sdf
  - generated_worlds/narrow_500_003.sdf
  - generated_worlds/narrow_501_000.sdf
  - generated_worlds/narrow_501_001.sdf
  - generated_worlds/narrow_501_002.sdf
  - generated_worlds/narrow_501_003.sdf
seeds: [0]
strategies: [random-walk, frontier]
time_limit: 900
targets:
  strategy: frontier
  min_coverage_300s: 0.95
  min_coverage_end: 0.98
  min_key_share: 0.90
  max_linear_speed: 0.255  # [m/s]
  max_angular_speed: 0.534  # [rad/s]
  max_linear_speed_near: 0.102  # [m/s]
  max_false_free: 0.01
  beats: random-walk
report:
  file: comparison_generated.md
  title: "Strategy comparison: random-walk vs frontier (generated worlds)"
