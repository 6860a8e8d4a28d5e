# Waypoint -> discrete action.
angle_threshold_deg: 12.5   # forward when the waypoint lies within this angle
