# The default scenario with a denser table: the same arm, table and objects, randomised within a
# smaller region (24 x 40 cm) with 2 cm gaps, so the goals are closer together, as on HARMONIC's
# plate (three marshmallows). For studies: `scripts/study --scenario diagrams/dense.yaml`.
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
- add_model:
    name: jar
    file: package://drake_sa_models/scene/objects/jar.sdf
    default_free_body_pose:
      body: {translation: [0.58, 0.22, 0.0]}
- add_model:
    name: phone
    file: package://drake_sa_models/scene/objects/phone.sdf
    default_free_body_pose:
      body:
        translation: [0.70, 0.04, 0.0]
        rotation: !Rpy {deg: [0.0, 0.0, 20.0]}
- add_model:
    name: pitcher
    file: package://drake_sa_models/scene/objects/pitcher.sdf
    default_free_body_pose:
      body:
        translation: [0.72, -0.24, 0.0]
        rotation: !Rpy {deg: [0.0, 0.0, 90.0]}
- add_model:
    name: cup
    file: package://drake_sa_models/scene/objects/cup.sdf
    default_free_body_pose:
      body: {translation: [0.57, -0.10, 0.0]}
- add_model:
    name: floor
    file: package://drake_sa_models/scene/floor.sdf
- add_weld:
    parent: world
    child: floor::body
    X_PC:
      translation: [0.0, 0.0, -0.74]
goals:
- {object: jar}
- {object: phone}
- {object: pitcher}
- {object: cup}
layout:
  randomize: true
  region_min: [0.56, -0.20]
  region_max: [0.80, 0.20]
  min_gap: 0.02
duration: 30.0
seed: 0
