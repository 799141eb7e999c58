"""Tests of our JACO2 j2s7s300 model against Kinova's published kinematics and limits."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from tests.support import REPO

JACO_DIR = REPO / "models" / "jaco"
URDF = JACO_DIR / "j2s7s300.urdf"
GENERATOR = JACO_DIR / "generate_jaco.py"
P = "j2s7s300_"
ARM_JOINTS = [f"{P}joint_{i}" for i in range(1, 8)]
FINGER_JOINTS = [f"{P}joint_finger_{i}" for i in range(1, 4)]
CANDLE = [math.pi] * 7
Q_CHECK = [1.80, 3.44, 3.14, 0.76, 4.63, 4.49, 5.03]
FK_TOLERANCE = 0.002  # m


@dataclass
class Jaco:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: object

    def context(self, arm: list[float], fingers: tuple[float, ...] = (0.0, 0.0, 0.0)) -> Context:
        """A diagram context with the arm and finger joints at the given angles."""
        context = self.diagram.CreateDefaultContext()
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        for name, angle in zip(ARM_JOINTS + FINGER_JOINTS, list(arm) + list(fingers)):
            self.plant.GetJointByName(name).set_angle(plant_context, angle)
        return context

    def pose(self, context: Context, frame: str, relative_to: str = f"{P}link_base"):
        return self.plant.CalcRelativeTransform(
            self.plant.GetMyContextFromRoot(context),
            self.plant.GetFrameByName(relative_to), self.plant.GetFrameByName(frame))


@pytest.fixture(scope="module")
def jaco() -> Jaco:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(plant)
    parser.SetStrictParsing()  # Any parser warning fails the test.
    parser.AddModels(str(URDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(f"{P}link_base"))
    plant.Finalize()
    return Jaco(builder.Build(), plant, scene_graph)


def test_bodies_joints_and_actuators(jaco: Jaco) -> None:
    plant = jaco.plant
    links = (["link_base"] + [f"link_{i}" for i in range(1, 8)] + ["end_effector"]
             + [f"link_finger_{i}" for i in range(1, 4)]
             + [f"link_finger_tip_{i}" for i in range(1, 4)])
    for link in links:
        assert plant.HasBodyNamed(P + link)
    assert plant.num_positions() == 10
    assert plant.num_velocities() == 10
    assert plant.num_actuators() == 10
    assert plant.num_actuated_dofs() == 10


@pytest.mark.parametrize("arm, expected", [
    (CANDLE, (0.0, -0.013, 1.2603)),
    (Q_CHECK, (0.2148, -0.2670, 0.5047)),
])
def test_end_effector_forward_kinematics(jaco: Jaco, arm: list[float], expected: tuple) -> None:
    p = jaco.pose(jaco.context(arm), f"{P}end_effector").translation()
    np.testing.assert_allclose(p, expected, atol=FK_TOLERANCE)


def test_dh_lengths_in_candle_pose(jaco: Jaco) -> None:
    context = jaco.context(CANDLE)

    def height(frame: str) -> float:
        return jaco.pose(context, frame).translation()[2]

    d1, d2, d3, d4, d5, d6, d7 = 0.2755, 0.205, 0.205, 0.2073, 0.1038, 0.1038, 0.160
    assert height(f"{P}link_2") == pytest.approx(d1, abs=1e-3)
    assert height(f"{P}link_4") - height(f"{P}link_2") == pytest.approx(d2 + d3, abs=1e-3)
    assert height(f"{P}link_6") - height(f"{P}link_4") == pytest.approx(d4 + d5, abs=1e-3)
    assert height(f"{P}end_effector") - height(f"{P}link_6") == pytest.approx(d6 + d7, abs=1e-3)


POSITION_LIMITS_DEG = {2: (47.0, 313.0), 4: (30.0, 330.0), 6: (65.0, 295.0)}


@pytest.mark.parametrize("joint", range(1, 8))
def test_arm_joint_limits(jaco: Jaco, joint: int) -> None:
    plant_joint = jaco.plant.GetJointByName(f"{P}joint_{joint}")
    lower, upper = np.radians(POSITION_LIMITS_DEG.get(joint, (-np.inf, np.inf)))
    assert plant_joint.position_lower_limits()[0] == lower
    assert plant_joint.position_upper_limits()[0] == upper
    velocity = math.radians(36.0 if joint <= 4 else 48.0)
    assert plant_joint.velocity_lower_limits()[0] == -velocity
    assert plant_joint.velocity_upper_limits()[0] == velocity
    assert velocity == pytest.approx(0.628 if joint <= 4 else 0.838, abs=5e-4)


def _effort_limits(plant: MultibodyPlant) -> dict[str, float]:
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    return {actuator.joint().name(): actuator.effort_limit() for actuator in actuators}


def test_effort_limits(jaco: Jaco) -> None:
    expected = dict(zip(ARM_JOINTS, [40.0, 80.0, 40.0, 40.0, 20.0, 20.0, 20.0]))
    expected.update({name: 2.0 for name in FINGER_JOINTS})
    assert _effort_limits(jaco.plant) == expected


@pytest.mark.parametrize("name", FINGER_JOINTS)
def test_finger_joint_limits(jaco: Jaco, name: str) -> None:
    joint = jaco.plant.GetJointByName(name)
    assert joint.type_name() == "revolute"
    assert joint.position_lower_limits()[0] == 0.0
    assert joint.position_upper_limits()[0] == 1.51
    assert joint.velocity_upper_limits()[0] == 1.0


def test_masses(jaco: Jaco) -> None:
    expected = {"link_base": 0.46784, "link_1": 0.7477, "link_2": 0.8447, "link_3": 0.8447,
                "link_4": 0.6763, "link_5": 0.463, "link_6": 0.463, "link_7": 0.727,
                "end_effector": 0.0}
    expected.update({f"link_finger_{i}": 0.01 for i in range(1, 4)})
    expected.update({f"link_finger_tip_{i}": 0.01 for i in range(1, 4)})
    for link, mass in expected.items():
        assert jaco.plant.GetBodyByName(P + link).default_mass() == mass, link


LINK_4_LENGTH = math.hypot(0.2073, 0.0114)


@pytest.mark.parametrize("link, expected_inertia, p_BoBcm", [
    # Base: solid cylinder, r = 0.05, from the base origin to joint 1.
    ("link_base", SpatialInertia.SolidCylinderWithMass(0.46784, 0.05, 0.15675, [0, 0, 1]),
     [0.0, 0.0, 0.15675 / 2]),
    # Link 2: solid capsule, r = 0.045, from joint 2 to joint 3 (0, -0.205, 0).
    ("link_2", SpatialInertia.SolidCapsuleWithMass(0.8447, 0.045, 0.205, [0, 1, 0]),
     [0.0, -0.1025, 0.0]),
    # Link 4: solid capsule, r = 0.04, from joint 4 to joint 5 (0, 0.2073, -0.0114).
    ("link_4", SpatialInertia.SolidCapsuleWithMass(
        0.6763, 0.04, LINK_4_LENGTH, np.array([0.0, 0.2073, -0.0114]) / LINK_4_LENGTH),
     [0.0, 0.10365, -0.0057]),
])
def test_inertia_is_uniform_solid_primitive(jaco: Jaco, link: str,
                                            expected_inertia: SpatialInertia,
                                            p_BoBcm: list[float]) -> None:
    M_BBo_B = jaco.plant.GetBodyByName(P + link).default_spatial_inertia()
    np.testing.assert_allclose(M_BBo_B.get_com(), p_BoBcm, atol=1e-12)
    I_BBcm_B = M_BBo_B.Shift(M_BBo_B.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    expected = expected_inertia.CalcRotationalInertia().CopyToFullMatrix3()
    np.testing.assert_allclose(I_BBcm_B, expected, rtol=1e-8, atol=1e-12)


def test_end_effector_axes(jaco: Jaco) -> None:
    """In the candle pose the hand points up: EE +z is the approach direction (out of the palm)."""
    context = jaco.context(CANDLE)
    R_BE = jaco.pose(context, f"{P}end_effector").rotation().matrix()
    np.testing.assert_allclose(R_BE[:, 2], [0, 0, 1], atol=1e-12)
    # In link_7, EE is at 0.16 m along -z, with x_E = y_7, y_E = x_7, z_E = -z_7.
    X_7E = jaco.pose(context, f"{P}end_effector", relative_to=f"{P}link_7")
    np.testing.assert_allclose(X_7E.translation(), [0, 0, -0.16], atol=1e-15)
    np.testing.assert_allclose(X_7E.rotation().matrix(), [[0, 1, 0], [1, 0, 0], [0, 0, -1]],
                               atol=1e-15)


def _tip_ends_in_ee(jaco: Jaco, closure: float) -> np.ndarray:
    """Centres of the three fingertip capsules' far ends, in the end-effector frame."""
    context = jaco.context(CANDLE, (closure,) * 3)
    return np.array([jaco.pose(context, f"{P}link_finger_tip_{i}", f"{P}end_effector")
                     .multiply([0.04, 0.0, 0.0]) for i in range(1, 4)])


def test_fingers_close_along_ee_x_toward_the_axis(jaco: Jaco) -> None:
    open_tips = _tip_ends_in_ee(jaco, 0.0)
    half_closed = _tip_ends_in_ee(jaco, 0.6)
    # Finger 1 (the thumb) is on EE +x, fingers 2 and 3 on EE -x, mirrored in y.
    assert open_tips[0, 0] > 0.06 and abs(open_tips[0, 1]) < 0.01
    assert open_tips[1, 0] < -0.05 and open_tips[2, 0] < -0.05
    assert open_tips[1, 1] == pytest.approx(-open_tips[2, 1], abs=1e-12)
    # Closing moves every tip toward the EE z axis, mostly along EE x.
    radius_open = np.hypot(open_tips[:, 0], open_tips[:, 1])
    radius_closed = np.hypot(half_closed[:, 0], half_closed[:, 1])
    assert np.all(radius_closed < radius_open - 0.03)
    assert half_closed[0, 0] < open_tips[0, 0] - 0.03
    assert np.all(half_closed[1:, 0] > open_tips[1:, 0] + 0.02)


def test_open_hand_leaves_space_between_fingers(jaco: Jaco) -> None:
    context = jaco.context(CANDLE)
    query = jaco.scene_graph.get_query_output_port().Eval(
        jaco.scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    X_BE = jaco.pose(context, f"{P}end_effector")  # The base is welded at the world origin.
    for z in (0.0, 0.02, 0.04):  # Points on the approach axis, from the EE origin outward.
        p_W = X_BE.multiply([0.0, 0.0, z])
        results = query.ComputeSignedDistanceToPoint(p_W, threshold=0.2)
        bodies = [jaco.plant.GetBodyFromFrameId(inspector.GetFrameId(r.id_G)) for r in results]
        finger_distances = [r.distance for r, body in zip(results, bodies)
                            if "finger" in body.name()]
        assert len(finger_distances) == 6
        assert min(finger_distances) > 0.03, z


def test_no_self_collision(jaco: Jaco) -> None:
    inspector = jaco.scene_graph.model_inspector()
    assert inspector.num_geometries() > 0
    assert inspector.GetCollisionCandidates() == set()


def _load_generator(monkeypatch):
    spec = importlib.util.spec_from_file_location("generate_jaco", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look their module up.
    spec.loader.exec_module(module)
    return module


def test_generator_check_passes() -> None:
    result = subprocess.run([sys.executable, str(GENERATOR), "--check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_generator_check_fails_on_stale_urdf(tmp_path: Path, monkeypatch, capsys) -> None:
    generator = _load_generator(monkeypatch)
    stale = tmp_path / "j2s7s300.urdf"
    stale.write_text(URDF.read_text().replace('value="0.8447"', 'value="0.9"', 1))
    monkeypatch.setattr(generator, "URDF_PATH", stale)
    assert generator.main(["--check"]) == 1
    assert "differs from the parameter table" in capsys.readouterr().err
    assert generator.main([]) == 0
    assert generator.main(["--check"]) == 0
