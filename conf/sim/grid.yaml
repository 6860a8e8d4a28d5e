# Fast kinematic backend: disk collisions on the grid, depth by 2.5D ray casting.
name: grid            # [grid | pybullet] sim=grid
time_step_s: 0.05     # [float > 0] simulated duration of one action
render_depth: true    # [bool] false: observations carry no depth (timing motion alone; an episode needs depth)
