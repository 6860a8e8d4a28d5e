# Physical simulation: PyBullet (DIRECT), dynamic robot bodies, CPU depth rendering.
name: pybullet
gui: false
time_step_s: 0.05         # simulated duration of one action
physics_hz: 240
wall_merge: true          # merge wall cells into few boxes so large maps load fast
render_depth: true
