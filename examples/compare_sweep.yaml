# Your strategy against the built-in frontier explorer, on two bundled worlds and two
# generated arenas, three seeds each:
#   python -m tb_explore sweep examples/compare_sweep.yaml --workers 2 --out sweep_out
worlds: [practice, maze, {generate: {kind: rooms, count: 2, seed: 5}}]
seeds: [0, 1, 2]
strategies: [frontier, wall_follower.py:WallFollower]  # file paths relative to this file
time_limit: 600
