# HARMONIC's shared-autonomy task (Newman et al. 2018, the HARMONIC data set; the joystick-only
# belief figures of the IROS 2021 study on it), laid out with drake-sa's arm, table and objects.
# The scenario the simulated joystick user is calibrated on (drake-sa calibrate).
#
# The same as HARMONIC: a seated user beside a wheelchair-style arm at the near edge of the
# table; three candidate goals close together in front of them; each goal approached from above;
# the user on Kinova's 2-axis modal joystick (modes x-y, z-yaw, pitch-roll); shared autonomy by
# the belief over the goals.
# Not the same: HARMONIC's arm is a 6-DOF Kinova MICO carrying a fork, its goals are three
# marshmallows (2-3 cm) a few cm apart on a plate, and a trial's teleoperation ends when the user
# starts the autonomous spearing above a morsel. Here the arm is the 7-DOF JACO2 (j2s7s300) with
# its three-finger hand, the goals are a jar, a cup and a phone (8-15 cm across, footprints 2-3
# cm apart: their sizes and the open hand allow no closer), and a trial ends when the hand
# reaches a grasp. The objects are larger and further apart than morsels, so, seen from the
# start, they are less alike in direction than HARMONIC's: the calibrated heading error makes up
# for that, and is therefore a property of this layout's user, not a per-person measurement.
# The world frame is the robot's base frame: +x away from the user across the table, +z up; the
# table top is at z = 0.
plant_config:
  time_step: 0.002
  discrete_contact_approximation: sap
  contact_model: point
directives:
- add_model:
    name: jaco
    file: package://drake_sa_models/jaco/j2s7s300.urdf
    # Home: the hand 0.35 m in front of the base, 0.35 m up, pointing 60 degrees down.
    default_joint_positions:
      j2s7s300_joint_1: [1.026]
      j2s7s300_joint_2: [3.441]
      j2s7s300_joint_3: [2.431]
      j2s7s300_joint_4: [1.053]
      j2s7s300_joint_5: [5.815]
      j2s7s300_joint_6: [3.958]
      j2s7s300_joint_7: [3.673]
- add_weld:
    parent: world
    child: jaco::j2s7s300_link_base
- add_model:
    name: table
    file: package://drake_sa_models/scene/table.sdf
- add_weld:
    parent: world
    child: table::body
    X_PC:
      translation: [0.55, 0.0, 0.0]
# The three goals, close together in the middle of the table in front of the seated user, as
# HARMONIC's three morsels on one plate: a jar and a cup side by side toward the user, the phone
# (flat, like a morsel on a plate) behind them. Footprints about 3 cm apart (jar and cup 11 cm
# between centres; the phone's 15 cm long side lies along x), which leaves room for the open hand
# above each one: every goal is taken from above.
- add_model:
    name: jar
    file: package://drake_sa_models/scene/objects/jar.sdf
    default_free_body_pose:
      body: {translation: [0.56, 0.10, 0.0]}
- add_model:
    name: cup
    file: package://drake_sa_models/scene/objects/cup.sdf
    default_free_body_pose:
      body: {translation: [0.56, -0.01, 0.0]}
- add_model:
    name: phone
    file: package://drake_sa_models/scene/objects/phone.sdf
    default_free_body_pose:
      body:
        translation: [0.70, 0.045, 0.0]
        rotation: !Rpy {deg: [0.0, 0.0, 90.0]}
- add_model:
    name: floor
    file: package://drake_sa_models/scene/floor.sdf
- add_weld:
    parent: world
    child: floor::body
    X_PC:
      translation: [0.0, 0.0, -0.74]
# From above, as HARMONIC's fork comes down on a morsel (a cylinder's top grasps hold its rim).
goals:
- {object: jar, grasp: top}
- {object: cup, grasp: top}
- {object: phone, grasp: top}
# A study redraws the layout per scene within a 28 x 30 cm "plate" with 2 cm gaps (HARMONIC's
# plate holds its morsels a few cm apart).
layout:
  randomize: false
  region_min: [0.50, -0.10]
  region_max: [0.78, 0.20]
  min_gap: 0.02
duration: 30.0
seed: 0
# The simulated user calibrated to HARMONIC (drake-sa calibrate). To use this user on another
# layout, copy this block into that scenario (or run drake-sa calibrate --scenario OTHER.yaml
# --user-from diagrams/harmonic.yaml). Fields not set here keep UserConfig's defaults
# (drake_sa/sim/scenario.py). The figures quoted are drake-sa studies under shared (gaze off),
# 10 users x 4 scenes, seed 0: the joystick belief's median stabilisation fraction.
user:
  # HARMONIC's users steer with Kinova's 2-axis joystick in its three modes (x-y, z-yaw,
  # pitch-roll): a fact of the task, not a fitted number. On this layout it is what brings the
  # median to HARMONIC's range (the modal user with UserConfig's other defaults: 0.36).
  modal: true
  # The deviation is carried by the correlated heading error below, not by a fresh Boltzmann
  # draw every 25 ms tick, which averages out at 40 Hz and makes the signal jump from tick to
  # tick: the direction chosen is otherwise the best one. With this, 0.46 (heading_sigma 0).
  # The 5% white deflection noise (UserConfig's default) stays.
  rationality: .inf
  # Heading error: the pushed translation turned about the vertical by an Ornstein-Uhlenbeck
  # angle of stationary SD heading_sigma and time constant heading_tau. On this layout the
  # median is 0.44-0.48 for every heading_sigma from 0 to 0.45 rad: it is set by which goal the
  # first moves favour (a trial whose goal it is settles at once, the others when the hand is
  # over their goal), so HARMONIC's 45% does not pin heading_sigma down. 0.3 rad (17 deg SD) is
  # our choice within that range: a person's aim wanders, and on layouts whose goals are
  # further apart it is what delays the belief (default.yaml: 0.01 without it). tau of the
  # order of a second, a few reaction times, is our choice too.
  heading_sigma: 0.3    # rad
  heading_tau: 1.0      # s
  # HARMONIC's participants chose their morsel each trial; the user looks the objects over
  # before its first input (its eyes: drake_sa/humans/eyes.py, "Choosing the goal"), and the
  # arm waits. Simple value-based choices between snacks take of the order of 2 s, less when
  # the choice is easy (Krajbich et al. 2010); HARMONIC's morsels are alike and chosen trial
  # after trial, so 1.5 s is our choice, set before measuring anything with it. The figures
  # quoted above were measured without it; with it the median is 0.55 (drake-sa calibrate,
  # seed 0): no belief settles before the first input.
  decision_time: 1.5    # s
