# A REGRESSION GUARD, not an accuracy claim: test/test_broad_regression.py fails when the
# shipped defaults get worse on the 17 bundled BROAD trials than when these were set. The
# defaults were chosen on these same trials, so these in-sample figures flatter them; the
# honest figures are the out-of-fold ones of bench/accuracy.py --cv (leave one class out).
# Limits: total RMSE (deg) over the movement phases with the shipped defaults, as measured
# when set, plus 0.25 deg per trial; the means must not exceed the mean limits.
# Set by issue 15 (online hard iron on), bench/accuracy.py --cv in one run with VQF:
# in-sample 9D 1.714, 6D 2.193; out-of-fold 9D 1.701, 6D 2.166; with the 2σ coverage band
# that --cv now applies by default (acc15): out-of-fold 9D 1.886, 6D 2.193
# (VQF real-time 2.363, 2.244). Before it: 9D 1.817 (trial 32 1.91, 34 2.78, 36 1.77, 26 1.52).
# Issue 15's second session (offset present from the start, read-off of a rest's confirming
# samples; limits unchanged): in-sample 9D 1.700, 6D 2.195; out-of-fold 9D 1.855, 6D 2.195;
# orientation_rate 9D 1.664, rigid_body (hand-held) 1.745.
# Issue 15's third session: the magnetometer's delay compensated (estimated online, 11.1-13.8
# ms on these trials): in-sample 9D 1.700 -> 1.555 (6D unchanged); per-trial 9D limits re-set
# to the new figures + 0.25 (28 rose from 1.93 to 2.57: its stationary magnet's field now
# passes the dip test, which the lag had failed); the 9D mean limit to 1.555 + 0.1.
# rigid_body loses (its 1-2 deg tilt error in motion reaches the heading through the dip where
# the lagged samples were rejected): hand-held 1.745 -> 1.815, defaults 2.276 -> 2.501; their
# limits re-set to these + 0.1. orientation_rate 1.664 -> 1.562 (limit unchanged).
# Issue 15's fourth session: heading_scale_noise (a rate-proportional heading process noise):
# in-sample 9D 1.555 -> 1.460, out of fold 1.583 -> 1.490 (6D unchanged); per-trial 9D limits
# re-set to the new figures + 0.25 (07 rose 1.64 -> 1.68, 09 1.18 -> 1.24, 24 1.12 -> 1.18,
# 32 0.93 -> 1.01; 21, 28, 30, 34, 36 fell by 0.25-0.40); the 9D mean limit to 1.460 + 0.1;
# orientation_rate 1.562 -> 1.448, rigid_body hand-held 1.815 -> 1.654, defaults 2.501 -> 2.307,
# their limits re-set to these + 0.1.
# Issue 15's fifth session: the magnetometer-delay estimate no longer low-passes field and
# rate before forming ω × b (biased by -1.5 ms in fast simulated motion); repeated (bit-
# identical) magnetometer readings are skipped (BROAD: 29 %); mag_heading_gate 20° -> 10° (the
# cross-validation's choice). In-sample 9D 1.460 -> 1.484 (the delay fix alone) -> 1.464
# (with the repeats skipped) -> 1.423 (with the gate); out of fold 1.490 -> 1.506 -> 1.490
# (that run's folds chose the gate; around the shipped defaults, whose gate was chosen on all
# trials, the same cross-validation gives 1.422); 6D unchanged. Every per-trial 9D limit re-set to the final figure + 0.25 (rounded
# up); the mean limits to the final means + 0.1, rounded up: orientation 1.423,
# orientation_rate 1.418, rigid_body hand-held 1.657, defaults 2.242.
mean_total_9d_max: 1.53
mean_total_6d_max: 2.25
# The other models, 9D, when first set: orientation_rate 1.783, rigid_body (with
# config/rigid_body_handheld.yaml) 1.718; limits +0.1. With the heading Jacobian taken at the
# reference field: orientation 1.817, orientation_rate 1.779, rigid_body 1.689. Now (fifth
# session, see above): orientation_rate 1.418, rigid_body 1.657; limits these + 0.1. Eighth
# session: orientation_rate's tilt low-pass keeps its gyroscope corrections (1.418 -> 1.400,
# 6D 2.232 -> 2.221); its limit re-set to 1.400 + 0.1. Then F's δθ-δω block at mid-step (the
# exact Jacobian to second order; at 40 Hz in fast rotation 4-10x less inclination error):
# orientation_rate 1.400 -> 1.411 (6D 2.221 -> 2.246), rigid_body hand-held 1.657 -> 1.670,
# defaults 2.242 -> 2.297 (the stationary and attached magnet trials 28, 30, 36); limits kept.
mean_total_9d_max_orientation_rate: 1.50
mean_total_9d_max_rigid_body: 1.76
# rigid_body with its shipped defaults (no preset), 9D, when first set: 2.238 (the former
# defaults, now config/rigid_body_navigation.yaml, gave 38.2 on these hand-held trials; 37.7
# in the fourth session, 38.1 in the fifth); now 2.242, limit + 0.1.
mean_total_9d_max_rigid_body_defaults: 2.35
per_trial_total_max:
  01_undisturbed_slow_rotation_A: {9D: 1.92, 6D: 5.08}
  03_undisturbed_slow_rotation_C: {9D: 2.03, 6D: 1.59}
  05_undisturbed_slow_rotation_with_breaks_B: {9D: 1.01, 6D: 0.83}
  07_undisturbed_fast_rotation_B: {9D: 1.96, 6D: 1.80}
  09_undisturbed_fast_rotation_with_breaks_B: {9D: 1.50, 6D: 1.42}
  10_undisturbed_slow_translation_A: {9D: 2.10, 6D: 1.01}
  12_undisturbed_slow_translation_C: {9D: 1.64, 6D: 1.59}
  14_undisturbed_slow_translation_with_breaks_B: {9D: 0.95, 6D: 0.83}
  16_undisturbed_fast_translation_B: {9D: 1.03, 6D: 0.91}
  21_undisturbed_fast_combined: {9D: 2.41, 6D: 4.02}
  24_disturbed_tapping_A: {9D: 1.41, 6D: 1.21}
  26_disturbed_phone_vibration_A: {9D: 1.87, 6D: 1.31}
  28_disturbed_stationary_magnet_A: {9D: 2.38, 6D: 3.94}
  30_disturbed_stationary_magnet_C: {9D: 1.98, 6D: 5.51}
  32_disturbed_attached_magnet_1cm: {9D: 1.28, 6D: 2.06}
  34_disturbed_attached_magnet_3cm: {9D: 1.27, 6D: 3.85}
  36_disturbed_attached_magnet_5cm: {9D: 1.79, 6D: 4.57}
