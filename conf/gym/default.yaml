# The Gymnasium env `ncm/Exploration-v0` (ncm_cli/envs/exploration.py, docs/gym.md): one env step
# is one planning cycle of the episode loop; every other key (sim, robots, planner.plan_every,
# episode.*, train.reward_*) applies to it as to `ncm eval`.
map_size: 128         # [int >= 1] the map observation is map_size x map_size pixels; a pixel covers k x k map cells,
                      # k = ceil(longest map side / map_size) (the map is padded, never stretched)
max_frontiers: 128    # [int >= 1] frontier-node slots in the observation and the action; when more nodes are
                      # reachable, the ones nearest to a robot (geodesic) fill the slots
scenes: null          # [str | null] null: every episode runs `scene`; a scene set (as for `scenes`, e.g.
                      # procedural:small,middle:0-99): each reset draws one from the env's seeded RNG
