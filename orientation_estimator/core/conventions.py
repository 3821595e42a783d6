r"""Conventions of the whole package, and how each seed-slide formula maps onto them.

Every other module points here. The seed is Gustafsson and Hendeby, *Kinematic Models*
(lecture slides, ``shared/seed``); its formulas mix two conventions, resolved as follows.

Convention used everywhere in the code
--------------------------------------
* Quaternions are Hamilton, scalar-first ``q = [w, x, y, z]``; the product is
  :func:`~orientation_estimator.core.rotation.quat_mul` (``i*j = k``).
* ``q_wb`` rotates body vectors into the world: ``v_w = q_wb ⊗ v_b ⊗ q_wb*``, and
  ``R_wb = quat_to_matrix(q_wb)`` with ``v_w = R_wb @ v_b``. This is REP-145's
  "orientation of the IMU frame in the world".
* World frame ENU (x east, y north, z up; REP-103); NED is offered at the ROS boundary only.
  Body frame x forward, y left, z up. SI units: rad, rad/s, m/s², s; magnetic field in tesla.
* Gravity ``g_w = [0, 0, -g]``; the accelerometer measures specific force, ``+g`` up at rest.
* ``omega_b`` is the angular rate of the body relative to the world, in body coordinates.
* The EKF's attitude error is a rotation vector in the *world* frame:
  ``q_true = Exp(delta_theta_w) ⊗ q_est`` (a left, or global, perturbation).
* ROS messages order quaternions ``(x, y, z, w)``; the reordering happens only in
  :mod:`orientation_estimator.ros.cdr` (the message encoders and decoders).

Slide formula → code
--------------------
* ``Q(q)`` (slide "Quaternion orientation in 3D"): the matrix printed is the usual Hamilton
  rotation matrix, so ``Q(q) == quat_to_matrix(q) == R_wb``. The slide's words "g in the body
  system is Qg" hold for its *earth-to-body* quaternion, which is our ``q_wb*``:
  ``g_b = Q(q_wb)^T g_w = R_bw g_w``.
* ``q̇ = ½ S(ω) q = ½ S̄(q) ω``: with the slides' ``S`` and ``S̄`` this is exactly
  ``q̇_wb = ½ q_wb ⊗ [0, ω_b]`` (checked entry by entry in the tests), so these formulas are used
  unchanged: :func:`~orientation_estimator.core.rotation.omega_matrix` is ``S(ω)`` and
  :func:`~orientation_estimator.core.rotation.xi_matrix` is ``S̄(q)``.
* The 22-state rigid-body slide writes ``q̇ = -½ S(ω) q``. For ``q_wb`` and body rates that sign
  integrates the rotation backwards; for the earth-to-body quaternion ``q_bw`` the correct rate
  is ``q̇_bw = -½ [0, ω_b] ⊗ q_bw``, a *left* product, which is not ``-½ S(ω) q_bw`` either. We
  therefore read the minus sign as the slide's earth-to-body wording and use ``+½ S(ω) q_wb``
  in every model. ``test/test_conventions_real.py`` integrates BROAD's gyroscope with both
  signs from the ground-truth start and shows that only ``+`` follows the ground truth.
* Sensor models (slide "Sensor model for kinematic model"): the slide's ``R(q)`` there maps
  world to body, i.e. ``R(q) = R_wb^T``:
  ``y_acc = R_wb^T (a_w - g_w) + b_acc``, ``y_mag = R_wb^T m_w + b_mag``,
  ``y_gyro = ω_b + b_gyro``.
* Euler angles (xyz rule, ``Q = Qx(φ) Qy(θ) Qz(ψ)`` with the slides' passive elementary matrices)
  give the earth-to-body matrix, so ``R_wb = Q^T = Rz(ψ) Ry(θ) Rx(φ)`` with active elementary
  rotations: roll φ about x, pitch θ about y, yaw ψ about z, the aerospace Z-Y-X sequence
  (scipy ``Rotation.from_euler('ZYX', [ψ, θ, φ])``). The slides' Euler-rate matrix maps body
  rates ``ω_b`` to ``(φ̇, θ̇, ψ̇)``; the extracted text lists the rows as ``φ̇, ψ̇, θ̇`` but the
  matrix rows are those of ``φ̇, θ̇, ψ̇``.
* Double-integrated quaternion: the extracted ``G(t)`` is garbled; integrating
  ``ω(t+τ) = ω(t) + τ w`` through ``q̇ = ½ S̄(q) ω`` gives ``G = [T²/4 S̄(q); T I₃]``, which is
  what :func:`.kinematics.motion.double_integrated_quaternion_discrete` returns.
  That ``G`` holds for a gyroscope sampling the rate at the end of the step. The filter
  :mod:`.models.orientation_rate` (model ``orientation_rate``) is fed MEMS samples, which are
  the mean rate over the step (what turned ``q``): there the rate change moves the attitude by
  ``T²``, i.e. ``G = [T²/2 S̄(q); T I₃]``, written for the rotation-vector error as
  ``[T² R_wb; T I₃]``.
  With the slides' factor the Monte Carlo attitude NEES was 53 (3 expected), with this one 2.9.
* Error states: every filter perturbs ``q`` multiplicatively (``δθ_w`` first); the additive
  form of the slides (``q`` in R⁴ with projection or a virtual measurement) is
  :mod:`.kinematics.additive`, kept for the comparison. The 22-state model's error state has
  21 entries (:mod:`.models.rigid_body`), ordered ``δθ, δω, δb_g, δp, δv, δa, δb_acc`` so that
  its rotational part matches :mod:`.models.orientation_rate`; the index layout below is the
  slides' nominal 22-state order.
"""

# Index layout of the 22-state rigid-body model (slide "Rigid body kinematics").
P = slice(0, 3)
V = slice(3, 6)
A = slice(6, 9)
Q = slice(9, 13)
W = slice(13, 16)
B_ACC = slice(16, 19)
B_GYRO = slice(19, 22)
RIGID_BODY_STATES = 22

GRAVITY = 9.80665
"""Standard gravity in m/s²; the filters take the local value as a parameter."""
