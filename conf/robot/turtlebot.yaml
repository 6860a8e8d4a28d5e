# TurtleBot 2 proportions.
radius: 0.18          # [float > 0] metres: the body is a disc of this radius (collisions, clearance)
height: 0.45          # [float > 0] metres: body height (PyBullet cylinder; mesh slices)
camera:               # forward-looking depth camera, level
  width: 128          # [int >= 1] pixels
  height: 128         # [int >= 1] pixels
  hfov_deg: 90.0      # [0 < float < 180] horizontal field of view
  near: 0.1           # [float >= 0] metres: nearer returns are dropped
  far: 5.0            # [float > 0] metres: depth range (farther is no return)
  mount_height: 0.4   # [float >= 0] metres above the floor
motion:               # discrete actions: FORWARD, LEFT, RIGHT, STAY (ncm_cli/sim/base.py)
  forward_m: 0.065    # [float > 0] metres per FORWARD
  turn_deg: 12.5      # [float > 0] degrees per LEFT / RIGHT
  forward_noise_m: 0.005 # [float >= 0] std of the FORWARD distance
  turn_noise_deg: 0.5 # [float >= 0] std of the heading drift per action
