# The quadrotor of `quadrotor` (thesis section 3.3, Table 5.1) flown by world-frame
# acceleration commands: a[0:3] * acceleration_max m/s^2 and a yaw rate a[3] *
# body_rate_max[2]. The vehicle's own geometric layer (attitude_gain, tilt_max) turns
# them into the thrust and body rates that the body-rate PID tracks.
defaults:
  - quadrotor
  - _self_
name: quadrotor_acceleration
acceleration_max: 5.0  # m/s^2, world-frame acceleration per axis at action +-1
frame: world           # world | heading: a[0:2] in the heading frame (turned about the vertical with the body's yaw), as a sensor.frame=heading observation is
