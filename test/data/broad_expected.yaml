# Regression thresholds for test/test_broad_regression.py: total RMSE (deg) over the
# movement phases with the shipped defaults, as measured by bench/accuracy.py when these
# were set, plus a margin of 0.25 deg per trial; the means must not exceed the mean limits.
# Measured means when set: 9D 1.742, 6D 2.114 (VQF real-time: 2.363, 2.244).
mean_total_9d_max: 1.85
mean_total_6d_max: 2.20
per_trial_total_max:
  01_undisturbed_slow_rotation_A: {9D: 2.09, 6D: 5.17}
  03_undisturbed_slow_rotation_C: {9D: 2.17, 6D: 1.61}
  05_undisturbed_slow_rotation_with_breaks_B: {9D: 1.12, 6D: 0.82}
  07_undisturbed_fast_rotation_B: {9D: 2.37, 6D: 1.75}
  09_undisturbed_fast_rotation_with_breaks_B: {9D: 1.68, 6D: 1.39}
  10_undisturbed_slow_translation_A: {9D: 2.25, 6D: 0.95}
  12_undisturbed_slow_translation_C: {9D: 1.51, 6D: 1.58}
  14_undisturbed_slow_translation_with_breaks_B: {9D: 1.01, 6D: 0.83}
  16_undisturbed_fast_translation_B: {9D: 1.10, 6D: 0.87}
  21_undisturbed_fast_combined: {9D: 3.62, 6D: 3.65}
  24_disturbed_tapping_A: {9D: 1.46, 6D: 1.28}
  26_disturbed_phone_vibration_A: {9D: 1.74, 6D: 1.30}
  28_disturbed_stationary_magnet_A: {9D: 2.50, 6D: 3.36}
  30_disturbed_stationary_magnet_C: {9D: 2.63, 6D: 5.59}
  32_disturbed_attached_magnet_1cm: {9D: 2.10, 6D: 1.98}
  34_disturbed_attached_magnet_3cm: {9D: 2.76, 6D: 3.85}
  36_disturbed_attached_magnet_5cm: {9D: 1.75, 6D: 4.20}
