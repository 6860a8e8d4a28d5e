# TurtleBot 2 proportions.
radius: 0.18          # metres: the body is a disc of this radius (collisions, clearance)
height: 0.45          # metres: body height (PyBullet cylinder; mesh slices)
camera:               # forward-looking depth camera, level
  width: 128          # pixels
  height: 128         # pixels
  hfov_deg: 90.0      # horizontal field of view
  near: 0.1           # metres: nearer returns are dropped
  far: 5.0            # metres: depth range (farther is no return)
  mount_height: 0.4   # metres above the floor
motion:               # discrete actions: FORWARD, LEFT, RIGHT, STAY (ncm_cli/sim/base.py)
  forward_m: 0.065    # metres per FORWARD
  turn_deg: 12.5      # degrees per LEFT / RIGHT
  forward_noise_m: 0.005 # std of the FORWARD distance
  turn_noise_deg: 0.5 # std of the heading drift per action
