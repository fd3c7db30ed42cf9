"""Every decision on the reference paper's gaps and slips, as shipped with the package.

The installed package cannot read the repository's ``docs/`` folder, so the report
embeds a copy of ``docs/assumptions.md``.  ``tests/test_report.py`` checks that the two
are identical when run from the repository: edit the doc, then paste it here.
"""

__all__ = ["ASSUMPTIONS_MARKDOWN"]

#: The text of ``docs/assumptions.md`` (Markdown), verbatim.
ASSUMPTIONS_MARKDOWN = r'''# Assumptions and decisions

**The paper.** Throughout this project "the paper" is the reference article "Modeling
and Control of a Quadrotor Drone with a Single-Joint Manipulator": a single-author
study (written in the first person) that derives a recursive Newton–Euler model of a
quadrotor carrying a one-joint arm, designs a PID position/attitude cascade with a
disturbance observer and an end-effector force feed-forward, and simulates two
scenarios in MATLAB/Simulink. The text the project implements names no author, venue
or date. Its sections are unnumbered and are cited by heading: the untitled
introduction; "System Description and Dynamics Modeling" (Table 1, the D-H parameters;
the rotation matrix `R^g_b`; the Newton–Euler recursion; the quadrotor's equations and
the combined equation; Table 2, the inertial parameters; the rotor inputs U1–U4);
"Position Controller Design for the Quadrotor Drone with Manipulator", shortened to
"Position Controller Design" (the position PID, `T_d`, `φ_d`, `θ_d`, the disturbance
observer, the force feed-forward; Tables 3 and 4, the gains); "Simulation Verification
and Results" (the two scenarios; Table 5, the results); "Conclusion and Future Work".
Its equations are unnumbered too and are cited by the quantity they define (for
example "the `ω̇2` line of the acceleration recursion").

Written as a specification for a Simulink study, the paper has gaps and slips. Each
item below states what the paper says or leaves out, then the decision taken and where
it is implemented and tested. "§n" in this file, and "docs/assumptions.md §n" anywhere
else in the project, is item n below; the numbering (§1–§25) is fixed so that citations
stay valid. Points found while implementing (gravity and `F_e`, the joint torque) sit
unnumbered beside the items they belong to. Frames and signs are in
`docs/conventions.md`.

## Model

**§1 Recursion direction.** The paper (System Description and Dynamics Modeling, the
recursive Newton–Euler paragraph) says: "Starting from the end-effector and moving
backward, I compute the forces and moments transmitted to the quadrotor drone", and
introduces the velocity equations as "the backward recursion". Those equations start
at the quadrotor (`ω1 = Ω_q`, `v1 = V_q + ω1 × d_bm,1`) and move out to link 2, and so
do the acceleration equations; only the force and moment equations (`F2`, `μ2`, then
`F1`, `μ1`) run backward from the end effector.

Decision: velocities and accelerations propagate outward (quadrotor → link 1 → link 2)
and forces and moments inward (end effector → link 1 → quadrotor), as in every
recursive Newton–Euler scheme; the paper's "backward" applies to the force pass only.
Implemented so in `qarm_ctrl/model/newton_euler.py`.

**§2 Angular-acceleration typo.** The paper (System Description and Dynamics Modeling,
the `ω̇2` line of the acceleration recursion) writes
`ω̇2 = ω̇1 + (q̈1 + ω1 × q̇1) R^g_bm R^bm_1 [0, 0, 1]ᵀ`: `ω1 × q̇1` crosses a vector with
a scalar, and the bracket adds a scalar to the result. Differentiating the paper's own
velocity line `ω2 = ω1 + q̇1 R^g_bm R^bm_1 [0, 0, 1]ᵀ` gives the standard form.

Decision: we use the standard `ω̇2 = ω̇1 + q̈1 z1 + ω1 × (q̇1 z1)` with
`z1 = R^g_bm R^bm_1 [0, 0, 1]ᵀ = R (−y_b)` (`qarm_ctrl/model/newton_euler.py`).

**§3 Algebraic loop.** In the paper (System Description and Dynamics Modeling) the
link forces contain the quadrotor's accelerations: `F1 = F2 + m1 (V̇_q + ω̇1 × d_bm,c1 +
…)`, with `ω̇1 = Ω̇_q` and `v̇1` built from `V̇_q`. The reaction `f = −F1`, `n = −μ1` then
enters the right-hand side of the combined equation
`[m_q 0; 0 I] [V̇_q; Ω̇_q] + [0; Ω_q × I Ω_q] = [F; τ] + [f; n]`, whose left-hand side
produces those same accelerations. The paper does not say how its simulation closes
this loop; feeding back the previous step's acceleration would be an approximation.

Decision: the simulation model is not the paper's "quadrotor equations + reaction
wrench" (whose wrench needs the accelerations it produces) but the exact coupled
multibody model of quadrotor, link 1 and link 2, derived with Kane's method
(`qarm_ctrl/model/derivation.py`) and solved with its 7×7 mass matrix. The paper's
Newton–Euler recursion is kept as written (corrected) and serves as an independent
check: fed the coupled model's accelerations it returns the wrench the coupled model
applies on the quadrotor and the joint torque that was input, to round-off
(`tests/test_model_crosscheck.py`).

**§4 Frames of the moments.** In the paper (System Description and Dynamics Modeling)
the recursion's vectors are in world axes (`d_bm,1 = R^g_bm [0, 0, L1]ᵀ`, joint axis
`R^g_bm R^bm_1 [0, 0, 1]ᵀ`), while the quadrotor's equations are Euler's equations in
body rates with the body inertia `I = diag(I_x, I_y, I_z)`. The paper does not say
about which point `μ2`, `μ1` and `n` are taken, that `n` must be rotated into body axes
before it is added to `τ`, or in which frame the link inertias `I1`, `I2` of Table 2
are given when they enter the world-axis equations.

Decision: the recursion works in world axes; moments are taken about the manipulator
base, which is the body origin = the quadrotor's own centre of mass (Σ_bm sits there),
so the reaction moment `n = −μ1` is directly the moment about the quadrotor's centre of
mass; it is rotated into body axes (`n_body = Rᵀ n`) for Euler's equations. The link
inertias are rotated into world axes, each taken in the frame its Table 2 labels name
(`docs/conventions.md`; `qarm_ctrl/model/newton_euler.py`).

**Gravity and the sign of F_e (found while implementing §1–4).** The paper's combined
equation `[m_q 0; 0 I][V̇; Ω̇] + … = [F; τ] + [f; n]` omits the quadrotor's own weight,
although its per-axis "quadrotor alone" form has `z̈ = F_z/m_q − g`; we include
`−m_q g e_z`. The paper calls `F_e` "an external force on the end-effector" without a
direction. In the recursion `F2 = F_e + m2(…)` the paper's `F_e` is the force the end
effector exerts **on the environment**; the plant input `fe` is the force applied
**to** the end effector, so `F_e = −fe`.

**§5 Attitude kinematics.** The paper (System Description and Dynamics Modeling) gives
the rotation `R^g_b` in terms of `Θ = [φ, θ, ψ]ᵀ` and Euler's equations for the body
rates `ω_x, ω_y, ω_z`, but no relation between `Θ̇` and the body rates, although the
controller (Position Controller Design) tracks the Euler angles `φ_d, θ_d, ψ_d`. Near
hover `Θ̇ ≈ ω`.

Decision: exact ZYX Euler-rate kinematics `Θ̇ = W(φ, θ) ω_b`,
`W = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]`, not the hover
approximation `Θ̇ ≈ ω` (`qarm_ctrl/model/kinematics.py`,
`tests/test_kinematics.py`). Singular at θ = ±90°, far outside the flight envelope
(a simulation whose roll or pitch exceeds 80° is stopped as diverged,
`qarm_ctrl/simulation/engine.py`).

**§6 Link lengths.** The paper's Table 1 has the link lengths `L1` (`d` of link 1) and
`L2` (`a` of link 2), but neither Table 1 nor Table 2 gives their values. Table 2's
link inertias fit slender rods (`I = m L² / 12`): `L1 = sqrt(12 · 2.4e-6 / 0.019) ≈
0.039 m` (from `I_x1 = I_y1`), `L2 = sqrt(12 · 2.9e-3 / 0.22) ≈ 0.398 m` (from
`I_y2 = I_z2`).

Decision: `L_1 = 0.04 m`, `L_2 = 0.4 m`, the slender-rod lengths rounded. Both are
`QuadArmParams` fields (`tests/test_params.py`). Link centres of mass at mid-length
(the paper's `d_bm,c1 = ½ d_bm,1`); link inertias are principal moments about each
link's own centre of mass with the small moment about the long axis
(`docs/conventions.md`).

**§7 Rotor coefficients.** The paper (System Description and Dynamics Modeling, the
rotor inputs after Table 2) writes `U1 = k_t Σ ω_ui²` with Table 2's
`k_t = 0.0047` ("thrust coefficient") and `k_d = 0.000228` ("drag coefficient"), both
without units. Read literally (N·s²), holding up the 1.679 kg vehicle needs ≈ 30 rad/s
per rotor, implausible for Table 2's propeller radius `r = 0.195 m` — a radius the
paper lists but never uses, which suggests non-dimensional coefficients `C_T`, `C_Q`.

Decision: both readings are offered by `QuadArmParams.rotor_coefficients`. Default
`"nondimensional"`: Table 2's `k_t`, `k_d` are `C_T`, `C_Q`, so
`k_T = C_T ρ π r⁴ = 2.615e-5 N·s²`, `k_Q = C_Q ρ π r⁵ = 2.474e-7 N·m·s²`
(ρ = 1.225 kg/m³), 396.8 rad/s (3,789 rpm) per rotor at hover, `k_Q/k_T = 9.5 mm` —
plausible for a 0.39 m propeller. `"dimensional"` takes them literally (29.6 rad/s at
hover). The control channels U1–U4 are the same in both; only rotor speeds and the
speed limit differ (`tests/test_params.py`). Rotor-speed limit `omega_max = 700 rad/s`
(≈ 6,700 rpm, thrust-to-weight ≈ 3.1 in the default reading) and `omega_min = 0`: these
are our assumptions, not the paper's; in the dimensional reading the limit is far from
binding unless lowered.

**§8 Rotor layout.** The paper (System Description and Dynamics Modeling, the rotor
inputs) defines `U2 = d k_t (ω_u4² − ω_u2²)` (roll), `U3 = d k_t (ω_u3² − ω_u1²)`
(pitch) and `U4 = k_d (ω_u1² − ω_u2² + ω_u3² − ω_u4²)` (yaw). These imply a "+" layout
(rotors 2 and 4 on one body axis, 1 and 3 on the other, at the distance `d`) with
rotors 1 and 3 spinning opposite to 2 and 4, but the paper states neither the rotor
positions, the axis directions nor the spin directions, nor what happens when a rotor
speed saturates. With z up, positive roll needs rotor 4 on +y, positive pitch needs
rotor 3 on −x.

Decision: "+" layout: rotor 1 at (+d, 0, 0) (front), rotor 2 at (0, −d, 0), rotor 3 at
(−d, 0, 0), rotor 4 at (0, +d, 0), in body axes with z up. Rotors 1 and 3 spin
clockwise seen from above, 2 and 4 counter-clockwise, so that the paper's U2, U3, U4
are the roll, pitch and yaw torques about +x_b, +y_b, +z_b. Saturation policy: roll and
pitch torque are preserved first, then collective thrust, then yaw
(`qarm_ctrl/controller/mixer.py`, `tests/test_mixer.py`).

**§9 Arm pose at q1 = 0.** The paper (System Description and Dynamics Modeling,
Table 1) gives the D-H rows link 1 (`θ = q_bm`, `d = L1`, `a = 0`, `α = −90°`) and
link 2 (`θ = q1`, `d = 0`, `a = L2`, `α = 90°`) and says the arm is "attached beneath
its center of mass", but states neither the orientation of the base frame Σ_bm in the
body frame nor the value of `q_bm`, so the pose at a given q1 follows only once these
are chosen. With Σ_bm pointing down, link 2 is horizontal at q1 = 0 and hangs at
q1 = −90°. Neither scenario (Simulation Verification and Results) states q1(0), nor
the arm pose during scenario 2.

Decision: with Table 1 and Σ_bm pointing down (`q_bm ≡ 0`: link 1 is rigid with the
body), q1 = 0 is the arm horizontal, pointing forward along +x_b; q1 = −π/2 hangs it
straight down; positive q1 raises it. The joint axis is z_1 = −y_b
(`qarm_ctrl/model/kinematics.py`, `tests/test_kinematics.py`). q1(0) of the scenarios
is decided in §16 and §17.

**Joint torque.** The paper's first scenario (Simulation Verification and Results)
says only that "joint q1 undergoes a constant angular acceleration of 0.005 rad/s²";
the paper names no joint torque and no joint actuator. The joint motor torque `tau_j`
acts on link 2 about z_1 = −y_b and its reaction on link 1 and the body. The plant
also has a prescribed-joint form (the joint acceleration imposed exactly, the torque
it takes reported), which is how the paper's first scenario is read.

## Control

**§10 Mass in the attitude-command formulas.** The paper (Position Controller Design)
writes `T_d = m_q sqrt(ẍ_d² + ÿ_d² + (z̈_d + g)²)` and
`φ_d = arcsin(m_q (ẍ_d sin ψ − ÿ_d cos ψ) / T_d)`, with `m_q` "the mass of the
quadrotor drone" (System Description and Dynamics Modeling; 1.44 kg in Table 2). The
vehicle the rotors must hold up weighs `m_q + m_1 + m_2 = 1.679 kg`, 14 % more.

Decision: `ControllerConfig.command_mass`: `"total"` (default) uses `m_q + m_1 + m_2`
in `T_d` — the weight the rotors must carry, which a designer knows; `"quadrotor"` uses
`m_q`, the paper's formulas read literally (the altitude integrator then makes up the
14 % deficit). The angle formulas do not depend on the mass (it cancels).
`qarm-ctrl reproduce` shows what the literal reading changes (hover scenario: RMS x
error 0.139 → 0.169 m baseline, 0.036 → 0.044 m with the observer).

**§11 The observer's properness.** The paper (Position Controller Design, the
disturbance observer; its Figure 1 is described as "conceptual") defines the estimate
`τ̂_dis = Q(s) ((G_n(s) − G(s))/G(s) τ_com + G_n(s)/G(s) τ_dis)` with the low-pass
`Q(s) = diag(g_1/(s + g_1), g_2/(s + g_2), g_3/(s + g_3))`; `G(s)` is "the actual
transfer function of the quadrotor drone attitude dynamics" and `G_n(s)` "the nominal
model", neither written out. For torque → angle, `G_n(s) = 1/(J s²)`, and the
observer's inverse path `Q G_n⁻¹ = g J s² / (s + g)` is improper: it cannot be
realised. Realisable options are an observer on the angular rate (`G_n = 1/(J s)`, the
gyro's signal) or a `Q` of relative degree ≥ 2 on the angle.

Decision: by default the observer inverts the nominal model on the measured body rate
(the gyro), `Q(s) J_n s` — proper for the paper's first-order `Q`. On the angle,
`Q(s) J_n s²` needs `Q` of relative degree ≥ 2; `disturbance_observer(...,
measurement="angle")` with a first-order `Q` raises a `ValueError` naming the relative
degree needed (`qarm_ctrl/controller/blocks.py`). `G_n` is the bare quadrotor
`1/(J_n s²)` with `J_n = I_x, I_y, I_z` (Table 2) unless a nominal inertia is given.

**§12 The compensated command.** The paper (Position Controller Design) writes
"The compensated torque input becomes `τ_com = τ_des − τ̂_dis + τ_dis`, where `τ_des`
is the output from the PID attitude controller. In practice, `τ_dis` is unknown, but
the observer approximates it". The formula describes the torque that reaches the plant
(the command plus the physical disturbance); a controller cannot add an unknown
`τ_dis`. Of the feed-forward the paper says only "This torque is added to `τ_com`",
not whether the observer sees it.

Decision: the controller's command is `τ_com = τ_des − τ̂_dis`; the physical
disturbance enters the plant, it is not added by the controller. The observer reads
`τ_com`; the feed-forward is added after it, `τ_cmd = τ_com + τ_ff` (the paper: "added
to τ_com"), so the observer and the feed-forward never compensate the same force twice
(`qarm_ctrl/controller/blocks.py`).

**§13 Missing observer bandwidth.** The paper (Position Controller Design) gives `Q`
one bandwidth `g_i` "for each Euler angle channel". Table 3 lists `g_2 = 3` (pitch)
and `g_3 = 0.1` (yaw), without units, and no `g_1` (roll); Table 4, the gains of the
force scenario, lists no observer bandwidth at all, although Table 5 reports that
scenario for the "integrated approach" with the observer; Table 3 lists no
feed-forward gains.

Decision: we take **`g_1 = g_2 = 3 rad/s`** (bandwidths in rad/s): roll is the other
tilt axis, with a similar inertia and the same attitude-loop role. Table 4 lists no
observer; its preset carries Table 3's bandwidths so a controller with the observer
can run in the force scenario. Table 3 lists no feed-forward gains; its preset keeps
Table 4's `K_x = K_y = 1`, unused in the hover scenario (no end-effector force)
(`qarm_ctrl/params.py`, `GAIN_PRESETS`; `tests/test_params.py`).

**§14 Derivative placement.** The paper (Position Controller Design) gives the
position law `ẍ_d = k_px (x_r − x) + k_ix ∫(x_r − x) dt + k_dx (ẋ_r − ẋ)`, whose
derivative acts on the error, but says of the attitude loop only that it "uses PID
control to track `φ_d, θ_d, ψ_d`" (gains `k_pφ` … `k_dψ` in Tables 3 and 4), without
a formula: whether the derivative acts on the error or on the measured rate is not
stated, and the two give different closed loops.

Decision: both are supported (`ControllerConfig.derivative`): `"error"` (default) gives
`k_d(φ̇_d − φ̇)` like the paper's position law, with the command's derivative filtered,
`s/(τ_f s + 1) φ_d`, `τ_f = 0.01 s`, and the measured part taken from the gyro;
`"measurement"` gives `−k_d ω`. With Table 3's gains only the derivative on the error
gives a stable closed loop (on the measurement the y/roll cascade has a pair at
+0.205 ± 2.197j), so the default is also the only reading under which the paper's
results can be stable (`tests/test_controller.py`). The price: the filtered derivative
of the attitude command passes the velocity measurements to the torque with a gain of
several hundred N·m per m/s, and steps of the command give torque kicks (37 N·m at
t = 0 of the force scenario). See `docs/analysis.md`.

**§15 `G_d(s)`.** The paper (Position Controller Design, the force feed-forward)
says: "For horizontal forces, the equivalent torque on the quadrotor drone is
approximated via a transfer function `G_d(s)`", and sets `τ_ff = K G_d(s) F_ext` with
`K = [K_x, K_y]` (Table 4: `K_x = K_y = 1`). `G_d` is never given, nor its dimensions
or sign; it has to be derived from the model (the lever arm of the end effector, and
how a horizontal force enters the position and attitude channels).

Decision: derived from the linearisation, not typed in: the ratio of the force → angle
and torque → angle paths, which for the rigid vehicle is the force's lever arm about
the system centre of mass (0.408 m with the arm hanging; roll for `fe_y`, −pitch for
`fe_x`). Yaw: `G_d["yaw"]` maps `fe_y` (a lever arm along x when the arm reaches
forward; zero when it hangs). The feed-forward is `τ_ff = −K G_d F` (the minus sign
makes it cancel); it assumes the force is known in world axes and yaw stays near zero
(both scenarios). With the arm raised the roll–yaw product of inertia couples the axes
and the per-axis `G_d` is no longer exact (`qarm_ctrl/linear/transfer.py`,
`docs/linear.md`).

## Scenarios and results

**§16 Scenario 1.** The paper (Simulation Verification and Results, first scenario):
hover at `[0, 0, 5]ᵀ` m with zero yaw while "joint q1 undergoes a constant angular
acceleration of 0.005 rad/s² over a 200-second simulation", which "induces reaction
torques on the quadrotor drone, particularly affecting the pitch angle"; baseline PID
against the controller with the observer, Table 3's gains. It states neither q1(0)
nor q̇1(0). From rest the motion sweeps q1 through 0.5 · 0.005 · 200² = 100 rad
(about 16 turns) and ends at 1 rad/s, so the reaction is a gravity torque that
oscillates ever faster, plus small inertial terms.

Decision: `hover-arm`: hover at (0, 0, 5) m, yaw 0; the joint acceleration
0.005 rad/s² is imposed exactly (the plant's prescribed-joint form) from rest at
**q1(0) = −π/2, arm hanging** — the paper states no q1(0); hanging is the natural
rest pose. It sweeps 100 rad (about 16 turns) and ends at 1 rad/s. `q1(0) = 0` moves
the numbers by < 1 % (`qarm-ctrl reproduce`).

**§17 Scenario 2.** The paper (Simulation Verification and Results, second scenario):
"tracking a trajectory along the y-direction at a constant velocity of 0.1 m/s while
an external force `F_ext,y` acts on the end-effector. The force increases linearly
from 0.001 N to 0.2 N over 200 seconds"; baseline against "the proposed controller
with force feedforward", Table 4's gains. The travel is 20 m. The paper states neither
the start point nor the arm pose, and the text introducing Table 5 calls the proposed
controller "the integrated approach — combining disturbance observer and force
feedforward".

Decision: `force-track`: y reference 0.1 m/s from (0, 0, 5) m (scenario 1's hover
point) for 200 s; `F_ext,y` ramps linearly 0.001 → 0.2 N, applied to the end
effector; the arm is **held hanging** (the paper states no pose). The "proposed
controller" is read as observer + feed-forward (the paper's "integrated approach");
feed-forward alone is run too.

**§18 Table 5.** The paper's Table 5 gives four numbers and two words, baseline
against proposed: hover under arm actuation, RMS x-error 1.2 / 0.3 m and max pitch
deviation 8.5 / 2.1 deg; trajectory under external force, RMS y-error 0.5 / 0.05 m and
control effort (norm of τ) "High, unstable" / "Stable, moderate". The text adds that
the RMS x error falls "by over 70%", that the overshoot stays "below 0.5 meters", that
without feed-forward the vehicle "begins to oscillate … as the force reaches
approximately 0.19 N", and that with it the position errors remain "within 0.1 m". The
paper does not define the windows of the metrics or the norm of the effort.

Decision: reported as this model and these gains produce it, side by side with the
paper, with every difference explained (`qarm-ctrl reproduce`, `docs/simulation.md`);
nothing is tuned to hit the paper's numbers.

## Realism (issue 12)

Effects the paper leaves out ("real-world implementation would involve sensor noise and
delays", Conclusion and Future Work), added as options whose defaults keep the paper's
ideal model, so Table 5 stays reproducible. Details and measured effects:
`docs/realism.md`.

**§19 Rotor dynamics.** The paper (System Description and Dynamics Modeling, the rotor
inputs U1–U4) makes the thrust and torques act the instant they are commanded. Decision:
`QuadArmParams.tau_m` [s], a first-order lag per rotor from commanded to actual speed,
`ω̇_i = (ω_i,cmd − ω_i)/τ_m`, the wrench being that of the actual speeds
(`qarm_ctrl/model/rotors.py`); `tau_m = 0` (default) is the paper's instantaneous model
and adds no block at all, so every result without it is unchanged bit for bit. The speed
limits act on the command (the mixer's saturation), so the speeds stay inside them. The
rotors sit on the controller side of the wrench analysis points, as the mixer does: a
torque disturbance `tau_*_dis` acts on the body, and the loop opened at `T` or `tau_*`
goes round the rotors (`Wiring.controller_side`). In the linear loop they are
`linearize_rotors` (each wrench channel `1/(τ_m s + 1)`, four poles at `−1/τ_m`). A run
starts with the rotors at the hover trim's speeds at the initial arm angle (the vehicle
was hovering), the linear loop's zero deviation; not at the first command, which would
carry the t = 0 derivative kick of a reference step into the rotors instantly. The lag
acts on the speeds, so the wrench is quadratic in the speed deviation: a 1 cm position
step (whose derivative kick moves the rotors by ±10 rad/s) differs from the linear loop
by 1.5e-3 of its peak, a 0.05 mm step by < 1e-6 (`tests/test_rotors.py`).

**§20 The `realistic` parameter set.** `QuadArmParams.preset("realistic")`
(`qarm_ctrl/data/params-realistic.toml`, a flat file like any `--params` file): the
paper's vehicle with `tau_m = 0.025 s`. The paper gives no motor data. The value is an
assumption taken from the spin-down time constant of the Gazebo/RotorS multicopter motor
model that PX4's simulated quadrotors use (`timeConstantDown = 0.025 s`, spin-up
`0.0125 s`), as one symmetric lag; the Table 2 propeller (r = 0.195 m, a 15-inch class
rotor) is larger than those vehicles', so its real constant is likely no smaller. Every
value the file adds names its source after `source:` (checked by a test).

## Sensors and estimation (issue 12)

The paper has no sensors: its controller reads the true state, and its conclusion
names "sensor noise and delays" and "state estimation and filtering techniques" as
future work. Everything below is therefore a decision of this workbench, not a reading
of the paper; the defaults (`qarm_ctrl/sensing/sensors.py`) and where each comes from:

**§21 Sensors.** Noise densities are *one-sided* amplitude spectral densities `n`
(σ per sample = `n·√(f_s/2)`); bias random walks are diffusions `K`
(Var[b(t) − b(0)] = `K²·t`). Sources quoted in the two-sided convention (Allan-variance
random-walk coefficients, Kalibr, rotors_simulator: σ = `N·√f_s`) are converted by
`n = √2·N` (docs/sensing.md).

- Gyro: noise density 4.80e-4 rad/s/√Hz one-sided (= √2 × 3.39e-4 two-sided), bias
  random walk 3.88e-5 rad/s/√s, turn-on bias σ 0.5 °/s: the ADIS16448 defaults of ETH
  Zurich's rotors_simulator (`gazebo_imu_plugin.h`: 2 × 35 °/h/√Hz "two-sided
  spectrum", 2 × 4 °/h/√s; the factor 2 is that simulator's margin over the datasheet,
  kept). Range ±1000 °/s (the ADIS16448's full scale); rate 1000 Hz, an assumption (the
  part outputs 819.2 Hz; 1 kHz is a whole multiple of the 500 Hz attitude loop of
  issue 12 item 4).
- Accelerometer: noise density 5.66e-3 m/s²/√Hz one-sided (= √2 × 4.0e-3), bias random
  walk 6.0e-3 m/s²/√s, turn-on bias σ 20 mg: the same source. Range ±18 g (ADIS16448
  full scale); rate 1000 Hz as the gyro.
- Position fix `motion-capture` (the default): 100 Hz, σ = 1 mm per axis, latency
  10 ms. Assumption: commercial optical tracking systems advertise sub-millimetre
  noise; 100 Hz and 10 ms are typical of a laboratory's stream to the vehicle over a
  radio link.
- Position fix `gnss-like`: 10 Hz, σ = 1.5 m per horizontal axis and 3 m vertical,
  latency 100 ms. Assumption: the order of a single-frequency receiver's stand-alone
  accuracy (about 2 m CEP horizontal, CEP ≈ 1.18 σ); the vertical error is commonly
  about twice the horizontal.
- Position fix `rtk-gnss`: 10 Hz, σ = 2 cm horizontal, 4 cm vertical, latency 50 ms.
  Assumption: the order of an RTK receiver's centimetre-level fix.
- Heading: 50 Hz, σ = 1°. Assumption: a magnetometer's heading after calibration, or
  the tracking system's yaw.
- Joint encoder: 4096 counts/rev (12 bit), 1000 Hz. Assumption: a typical absolute
  magnetic encoder on a small servo.

The IMU sits at the body origin (the quadrotor's own centre of mass, docs/assumptions.md
§9), aligned with the body axes, so it measures no lever-arm accelerations. Errors are
white plus a random-walk bias with a random turn-on value; scale factors,
misalignments, temperature, vibration and a GNSS fix's time-correlated error (real
receivers' errors wander over tens of seconds, so the white model is optimistic) are
not modelled. Each sensor's errors come from its own seeded stream (`sensor_rng`), one
draw per sensor sample.

## Metrics and start (issue 12)

How the results are measured and how a run begins: the paper defines neither.

**§22 Metrics from the integrator.** The paper does not define how its Table 5 metrics
are computed. Until now they came from the recorded samples (RMS over the `output_dt`
grid, saturation time by the rectangle rule, peaks the largest sample), so they moved
with `output_dt` (force-track's `rms_torque` 0.375 N m at 0.02 s, 0.215 N m at 0.001 s:
the t = 0 derivative kick lasts a few milliseconds and weighs whatever one sample
weighs). Decision: the fast engine integrates each integral metric's integrand (`e_x²`,
`e_y²`, `e_z²`, `‖τ_cmd‖²`, the saturation flag) as a quadrature state with the
closed loop's state, left out of the step-size control so the trajectory is unchanged
bit for bit; `RMS = √(∫e² dt / T)`, `control_energy = ∫‖τ_cmd‖² dt` [N² m² s],
`saturation_time = ∫ flag dt`. The steps do not depend on the output grid, so these
numbers are the same for every `output_dt` (a progress callback, which splits the run
into chunks, moves them at the tolerance level). The flag is discontinuous, so
`saturation_time` is exact to about one step per switch. Peaks are the largest of every
accepted step's end, the state errors' extrema inside a step on the continuous
extension (a golden-section search of the dense-output polynomial where the derivative
changes sign), and the samples. The python-control engine keeps the sample-based
values (`meta["metrics_from"]` says which). Table 5's numbers move accordingly
(`docs/realism.md`); nothing was tuned.

**§23 How the controllers start.** The paper does not say; a Simulink model starts every
integrator and filter at zero. Decision: scenario key `start`, `"cold"` (default: every
controller state zero, the paper's reading, so Table 5 stays as it was reproduced) or
`"bumpless"` (`qarm_ctrl/controller/start.py`): the integrating states (PID integrals,
and the observer's states, which integrate once its loop through the command is closed)
at the block's equilibrium with every error zero and the trim output (the hover wrench
at the initial arm angle); the settling states (derivative and feed-forward filters) at
rest for the inputs the block sees at t = 0. A run that starts hovering at its reference
then does not move, even with the arm level (where a cold start lets the vehicle pitch
until the integrator winds up), and force-track's t = 0 derivative kick (cold: 37 N m
requested, the rotors saturated for 12 ms) disappears. `hover-arm` (arm hanging, no trim
torque) is the same run either way. `qarm-ctrl reproduce` reports Table 5's
control-effort row both ways.

**§24 Contact with a wall.** The paper's second scenario applies a prescribed force at the
end effector; it models no contact. Decision (issue 12 item 7, `qarm_ctrl/simulation/
contact.py`): a flat wall, a Kelvin–Voigt penalty contact `F = n max(0, k δ + c δ̇)` for
penetration `δ > 0` along the wall's outward normal `n`, zero outside — it pushes and
never pulls; no friction along the wall (a sliding end effector meets no resistance); the
joint stays prescribed, so the wall does not move the arm (the torque the joint needs is
reported as `tau_j`). The wall's force adds to the scenario's end-effector force, so the
force feed-forward reads the total, as a wrist force sensor would. Only the compiled
engine models the wall. A wall whose free side does not hold the end effector at t = 0 is
refused.

**§25 Wind.** The paper models no aerodynamics beyond thrust and rotor torque. Decision
(issue 12 item 7, `qarm_ctrl/simulation/wind.py`): the air pushes the vehicle with the
quadratic drag of its velocity relative to the air, `F = ½ ρ C_D A |w − v| (w − v)`,
applied at the body origin (so it exerts no moment about it), with `drag_area` C_D A =
0.05 m² by default — an assumption of the order of a 450 mm-class quadrotor's frontal
area with C_D ≈ 1, not a measured value — and ISA sea-level density 1.225 kg/m³. Not
modelled: drag on the arm, the rotors' induced drag and blade flapping in a crosswind,
turbulence unless asked for (§26: a Dryden model needs an airspeed scale, which hover
does not give). The wind is a steady vector plus the classic 1-cosine gust. Only the
compiled engine models it.

**§26 Turbulence.** The paper models none. Decision (issue 12 item 7, `qarm_ctrl/
simulation/wind.py`, `turbulence = "dryden"` in `[wind]`): the Dryden spectra of
MIL-F-8785C (§3.7.2.1; the continuous forms MIL-HDBK-1797 repeats), with its
low-altitude scales (10–1000 ft: L_w = h, L_u = L_v = h/(0.177 + 0.000823 h)^1.2,
σ_w = 0.1 W20, σ_u = σ_v = σ_w/(0.177 + 0.000823 h)^0.4, W20 = 15/30/45 kt for
light/moderate/severe) or σ and L given directly. Taylor's frozen-turbulence hypothesis
turns the spatial spectra into temporal ones at an airspeed V; a hovering vehicle has
none of its own, so V is the steady wind's horizontal speed (the air mass carries the
field past it) unless `turbulence_airspeed` is given, and turbulence in still air
without it is refused. u is along the steady wind's horizontal direction, v across it,
w vertical (the standard's axes are the aircraft's; a hovering rotorcraft has no
forward axis, and the mean-wind axes keep u the longitudinal component). The
vehicle's own motion through the field (small next to V at hover), the turbulence's
rotational components (p_g, q_g, r_g) and its variation over the vehicle's size are not
modelled: the turbulence enters only as the air velocity in §25's drag. Each component
is sampled exactly from its forming filter on a fixed grid and joined linearly, seeded
per component, so the field does not depend on the integrator.

**§27 A payload picked up mid-run.** The paper's arm carries nothing. Decision (issue 12
item 7, `[payload] mass, time, velocity` in a scenario; `qarm_ctrl/model/derivation.py`,
`model/coupled.py`): the payload is a point mass at the end effector (no inertia of its
own, no offset from the tip), added to the Kane model as a particle, so link 2's own
mass, centre of mass and inertia stay Table 2's. The grab at `time` is instantaneous and
perfectly inelastic: from then on the payload moves with the end effector. During the
grab only the contact impulse between end effector and payload is impulsive — thrust,
gravity and the prescribed joint's torque are finite, and the joint's impulse is
internal to the vehicle — so the linear and angular momentum of vehicle plus payload
are conserved, and with them the generalised momentum of the rigid-body rows:
M⁺u⁺ = M⁻u⁻ + J_Eᵀ m_p v_p (v_p the payload's velocity before, at rest by default). The
joint is prescribed in the scenarios, so its servo keeps q̇₁ through the grab and takes
the joint row's impulse (with a torque-driven joint all seven rows would be conserved;
`pickup_jump(joint="torque")`). Positions do not jump. The kinetic energy lost is the
inelastic collision's. The controllers are not told: they keep the nominal model (the
command law's nominal mass, the observer's nominal inertias), as a vehicle that
grabs an unknown load would. Only the compiled engine models it; a run shortened below the
pick-up time (`simulate(duration=)`) ends before it, while a scenario file's pick-up
must lie inside its own run.
'''
