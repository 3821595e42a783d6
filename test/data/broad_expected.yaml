# A REGRESSION GUARD, not an accuracy claim: test/test_broad_regression.py fails when the
# shipped defaults get worse on the 17 bundled BROAD trials than when these were set. The
# defaults were chosen on these same trials, so these in-sample figures flatter them; the
# honest figures are the out-of-fold ones of bench/accuracy.py --cv (leave one class out).
# Limits: total RMSE (deg) over the movement phases with the shipped defaults, as measured
# when set, plus 0.25 deg per trial; the means must not exceed the mean limits.
# Set by issue 15 (acc15: gyro_scale_noise 0.0009, acc_noise_density 0.15), bench/accuracy.py
# --cv in one run with VQF: in-sample 9D 1.660, 6D 2.180; out-of-fold 9D 1.765, 6D 2.170
# (VQF real-time 2.363, 2.244). Before it (online hard iron on, 0.0012 / 0.12): in-sample
# 9D 1.714, 6D 2.193; before that: 9D 1.817 (trial 32 1.91, 34 2.78, 36 1.77, 26 1.52).
mean_total_9d_max: 1.75
mean_total_6d_max: 2.24
# The other models, 9D, when set (acc15): orientation_rate 1.632, rigid_body (with
# config/rigid_body_handheld.yaml) 1.626; limits +0.1. Before (0.0012 / 0.12):
# orientation_rate 1.783, rigid_body 1.718.
mean_total_9d_max_orientation_rate: 1.73
mean_total_9d_max_rigid_body: 1.73
# rigid_body with its shipped defaults (no preset), 9D, when set: 2.238 (the former defaults,
# now config/rigid_body_navigation.yaml, gave 38.2 on these hand-held trials); limit +0.1.
mean_total_9d_max_rigid_body_defaults: 2.34
per_trial_total_max:
  01_undisturbed_slow_rotation_A: {9D: 1.98, 6D: 5.13}
  03_undisturbed_slow_rotation_C: {9D: 2.23, 6D: 1.58}
  05_undisturbed_slow_rotation_with_breaks_B: {9D: 1.05, 6D: 0.85}
  07_undisturbed_fast_rotation_B: {9D: 2.27, 6D: 1.76}
  09_undisturbed_fast_rotation_with_breaks_B: {9D: 1.65, 6D: 1.41}
  10_undisturbed_slow_translation_A: {9D: 2.00, 6D: 1.12}
  12_undisturbed_slow_translation_C: {9D: 1.58, 6D: 1.61}
  14_undisturbed_slow_translation_with_breaks_B: {9D: 0.91, 6D: 0.82}
  16_undisturbed_fast_translation_B: {9D: 1.01, 6D: 0.88}
  21_undisturbed_fast_combined: {9D: 4.20, 6D: 3.97}
  24_disturbed_tapping_A: {9D: 1.41, 6D: 1.23}
  26_disturbed_phone_vibration_A: {9D: 1.81, 6D: 1.32}
  28_disturbed_stationary_magnet_A: {9D: 2.11, 6D: 3.72}
  30_disturbed_stationary_magnet_C: {9D: 2.91, 6D: 5.50}
  32_disturbed_attached_magnet_1cm: {9D: 1.05, 6D: 2.14}
  34_disturbed_attached_magnet_3cm: {9D: 1.94, 6D: 3.83}
  36_disturbed_attached_magnet_5cm: {9D: 2.37, 6D: 4.43}
