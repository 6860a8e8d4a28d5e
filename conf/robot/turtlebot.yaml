# TurtleBot 2 proportions.
radius: 0.18
height: 0.45
camera:
  width: 128
  height: 128
  hfov_deg: 90.0
  near: 0.1
  far: 5.0
  mount_height: 0.4
motion:
  forward_m: 0.065
  turn_deg: 12.5
  forward_noise_m: 0.005
  turn_noise_deg: 0.5
