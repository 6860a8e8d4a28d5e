# Physical simulation: PyBullet (DIRECT), dynamic robot bodies, CPU depth rendering.
name: pybullet  # [grid | pybullet]
gui: false                # [bool] PyBullet's GUI window (where a display exists)
time_step_s: 0.05         # [float > 0] simulated duration of one action
physics_hz: 240           # [int >= 1] physics substeps per simulated second (time_step_s x this per action)
wall_merge: true          # [bool] merge wall cells into few faces so large maps load fast
render_depth: true        # [bool] false: observations carry no depth (timing motion alone; an episode needs depth)
robot_mass_kg: 6.3        # [float > 0] TurtleBot 2 base
friction: 0.5             # [float >= 0] robot-wall / robot-robot contact friction (the ground is frictionless)
bump_tolerance_m: 0.01    # [float >= 0] a step ends this far off its commanded position: bumped
render_tile_m: 4.0        # [float > 0] scene geometry is split into square tiles; tiles out of every view are not rendered
render_face_max_m: 1.0    # [float > 0] merged faces are cut at this length (TinyRenderer scans each triangle's screen box)
solver_iterations: 10     # [int >= 1] contact solver iterations per substep (PyBullet's default 50 costs 2x for these simple contacts)
