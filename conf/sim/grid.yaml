# Fast kinematic backend: disk collisions on the grid, depth by 2.5D ray casting.
name: grid
time_step_s: 0.05
render_depth: true
