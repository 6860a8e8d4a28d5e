# Fast kinematic backend: disk collisions on the grid, depth by 2.5D ray casting.
name: grid            # sim=grid
time_step_s: 0.05     # simulated duration of one action
render_depth: true    # false: observations carry no depth (timing motion alone; an episode needs depth)
