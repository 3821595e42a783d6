# Preset: model rigid_body for hand-held or arm-mounted IMUs (bounded motion, no aiding).
# Load after the main file:
#   replay BAG --params-file config/orientation_estimator.yaml \
#              --params-file config/rigid_body_handheld.yaml
#   ros2 run orientation_estimator orientation_estimator_node --ros-args \
#       --params-file .../orientation_estimator.yaml --params-file .../rigid_body_handheld.yaml
# Without position or velocity aiding the accelerometer tells tilt from linear acceleration only
# through the motion model. Here the velocity is stationary with a short time constant (the
# body moves back and forth within reach), so the acceleration averages to zero quickly and
# the tilt stays observable during long motions; the acceleration itself is nearly white
# (short time constant, large jerk). Found by coordinate descent on six BROAD trials
# (07, 16, 01, 12, 26, 21; figures in README "Benchmarks"). Do not use it on vehicles: it pulls
# the velocity estimate toward zero within a fraction of a second.
/**:
  ros__parameters:
    model: rigid_body
    jerk_noise_density: 120.0          # m/s³/√Hz
    acc_time_constant: 0.05            # s
    velocity_time_constant: 0.0625     # s
    acc_noise_density: 0.015           # m/s²/√Hz
    angular_acc_noise_density: 30.0    # rad/s²/√Hz
