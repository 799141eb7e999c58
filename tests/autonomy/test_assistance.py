"""The goal belief estimator and the assistance controller, as Drake systems."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from drake_sa.autonomy.assistance import (
    OverrideParams,
    assistance_share,
    held_push,
    kept_share,
    override_clock,
    predict_then_act_belief,
)
from drake_sa.autonomy.goal_policy import TargetSet, evaluate_goals
from drake_sa.autonomy.systems.assistance_controller import AssistanceController
from drake_sa.autonomy.systems.goal_belief_estimator import GoalBeliefEstimator
from drake_sa.common.rotations import apply_twist
from drake_sa.humans.joystick import joystick_scaling

SCALING = joystick_scaling(0.2, 0.4)
I3 = np.eye(3)


def _targets(*positions) -> TargetSet:
    """One target per goal at the given positions, all with the identity orientation."""
    return TargetSet.stack([(np.array([p], float), I3[None]) for p in positions])


THREE_GOALS = _targets([0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [-0.5, 0.0, 0.0])


def _evaluation(X_WE, twist, targets=THREE_GOALS):
    """What the GoalEvaluator feeds the estimator and the controller."""
    return evaluate_goals(X_WE.translation(), X_WE.rotation().matrix(), np.asarray(twist),
                          targets)


def _step_estimator(dut, X_WE, twist, steps, context=None):
    context = context or dut.CreateDefaultContext()
    dut.GetInputPort("goal_evaluation").FixValue(context, _evaluation(X_WE, twist))
    for _ in range(steps):
        context.get_mutable_discrete_state().SetFrom(dut.EvalUniquePeriodicDiscreteUpdate(context))
    return context


def test_belief_starts_uniform_and_telescopes_to_the_maxent_formula():
    dut = GoalBeliefEstimator(3, 0.025, beta=1.0, floor=0.0)
    twist = np.array([0, 0, 0, 0.2, 0, 0])  # toward goal 0
    context = dut.CreateDefaultContext()
    dut.GetInputPort("goal_evaluation").FixValue(context, _evaluation(RigidTransform(), twist))
    np.testing.assert_allclose(dut.GetOutputPort("belief").Eval(context), np.full(3, 1 / 3))
    context = _step_estimator(dut, RigidTransform(), twist, 8, context)
    # With x and u fixed each step adds −β(Q − V)·Δt/Δt_la, so 8 steps sum to 8·0.25 of it.
    goals = evaluate_goals(np.zeros(3), I3, twist, THREE_GOALS)
    expected = np.exp(-(goals.Q - goals.V) * 8 * 0.25)
    np.testing.assert_allclose(dut.GetOutputPort("belief").Eval(context),
                               expected / expected.sum(), rtol=1e-12)
    # Moving straight at goal 0 at 0.2 m/s, the look-ahead lowers V_0 by (c + k)·0.02 = 0.049
    # and raises V_2 (behind) by as much: 0.098 of log-odds per look-ahead, 8·0.25 of them here.
    b = dut.GetOutputPort("belief").Eval(context)
    assert np.log(b[0] / b[2]) == pytest.approx(2 * 2.45 * 0.02 * 8 * 0.25, rel=1e-6)


def test_belief_invariants_on_random_inputs():
    rng = np.random.default_rng(7)
    dut = GoalBeliefEstimator(3, 0.025, floor=1e-3, hazard_rate=0.1)
    context = dut.CreateDefaultContext()
    for _ in range(300):
        p = rng.uniform(-0.6, 0.6, 3)
        twist = np.concatenate([rng.uniform(-0.4, 0.4, 3), rng.uniform(-0.2, 0.2, 3)])
        _step_estimator(dut, RigidTransform(p), twist, 1, context)
        b = dut.GetOutputPort("belief").Eval(context)
        assert b.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(b >= 1e-3 - 1e-15) and np.all(b <= 0.99 + 1e-12)
        np.testing.assert_allclose(dut.GetOutputPort("log_belief").Eval(context), np.log(b))


def _belief_along_a_path(period: float, duration: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The belief while the hand moves at 0.1 m/s along +x from the origin (goal 0 ahead)."""
    dut = GoalBeliefEstimator(3, period, beta=4.0, floor=0.0, cap=1.0)
    twist = np.array([0, 0, 0, 0.1, 0, 0])
    context = dut.CreateDefaultContext()
    times, beliefs = [], []
    for k in range(int(round(duration / period))):
        _step_estimator(dut, RigidTransform([0.1 * k * period, 0, 0]), twist, 1, context)
        times.append((k + 1) * period)
        beliefs.append(dut.GetOutputPort("belief").Eval(context).copy())
    return np.array(times), np.array(beliefs)


def test_halving_the_control_period_leaves_the_belief_nearly_unchanged():
    t1, b1 = _belief_along_a_path(0.025)
    t2, b2 = _belief_along_a_path(0.0125)
    assert b1[-1, 0] > 0.8  # the evidence is real...
    # ...and it accrues per second, not per tick: compare at the common times.
    np.testing.assert_allclose(b2[1::2], b1, atol=5e-3)


def test_no_living_reward_keeps_an_idle_user_uninformative():
    idle = np.zeros(6)
    X = RigidTransform([0.45, 0.0, 0.0])  # 5 cm from goal 0, inside its quadratic zone
    standard = GoalBeliefEstimator(3, 0.025)
    no_living = GoalBeliefEstimator(3, 0.025, living_reward=False)
    # With a living reward, idling where the one-step cost is cheaper is evidence for goal 0:
    # its C = 0.1·((c/δ)·0.05 + k) = 0.1807 against 0.245 for the far goals, 40 ticks of
    # β·ΔC·Δt/Δt_la = 1·0.0643·0.25 each.
    b = standard.GetOutputPort("belief").Eval(_step_estimator(standard, X, idle, 40))
    assert np.log(b[0] / b[1]) == pytest.approx(40 * (0.245 - 0.1807143) * 0.25, rel=1e-4)
    b = no_living.GetOutputPort("belief").Eval(_step_estimator(no_living, X, idle, 40))
    np.testing.assert_allclose(b, np.full(3, 1 / 3))


def test_extra_evidence_fuses_as_a_product():
    dut = GoalBeliefEstimator(3, 0.025, floor=0.0, evidence={"gaze": 1.0})
    context = dut.CreateDefaultContext()
    dut.GetInputPort("goal_evaluation").FixValue(context, _evaluation(RigidTransform(), np.zeros(6)))
    gaze = np.array([0.7, 0.2, 0.1])
    dut.GetInputPort("log_likelihood_gaze").FixValue(context, np.log(gaze))
    np.testing.assert_allclose(dut.GetOutputPort("belief").Eval(context), gaze)
    np.testing.assert_allclose(dut.GetOutputPort("joystick_belief").Eval(context), np.full(3, 1 / 3))


def _command(dut, p, user, belief, R=I3, targets=THREE_GOALS):
    context = dut.CreateDefaultContext()
    X_WE = RigidTransform(RotationMatrix(R), p)
    dut.GetInputPort("X_WE").FixValue(context, X_WE)
    dut.GetInputPort("V_WE_user").FixValue(context, user)
    dut.GetInputPort("belief").FixValue(context, belief)
    dut.GetInputPort("goal_evaluation").FixValue(context, _evaluation(X_WE, user, targets))
    return (dut.GetOutputPort("V_WE_command").Eval(context),
            dut.GetOutputPort("V_WE_assist").Eval(context))


def test_one_hot_belief_drives_to_that_goal():
    dut = AssistanceController(THREE_GOALS, SCALING)
    p, R = np.zeros(3), I3
    for _ in range(400):  # 10 s at 40 Hz with no user input: the assistance alone
        command, _ = _command(dut, p, np.zeros(6), np.array([0.0, 1.0, 0.0]), R)
        p, R = apply_twist(p, R, command, 0.025)
    assert np.linalg.norm(p - [0.0, 0.5, 0.0]) < 0.01


def test_split_belief_moves_toward_both_goals_in_a_shared_direction():
    # Two goals ahead in +x, one at 30 cm left and one at 30 cm right of the x axis.
    targets = _targets([0.6, 0.3, 0.0], [0.6, -0.3, 0.0], [-0.6, 0.0, 0.0])
    dut = AssistanceController(targets, SCALING)
    _, assist = _command(dut, np.zeros(3), np.zeros(6), np.array([0.5, 0.5, 0.0]),
                         targets=targets)
    # The halves' sideways pulls cancel; what is left is the shared direction, +x, at the
    # far-field speed (c + k)/R_t = 2.45/40 m/s times cos(atan(0.3/0.6)).
    np.testing.assert_allclose(assist[3:], [2.45 / 40 * 0.6 / np.hypot(0.6, 0.3), 0, 0],
                               atol=1e-9)


def test_alpha_zero_is_teleoperation_and_commands_stay_within_the_joystick_scaling():
    user = np.array([0.1, -0.2, 0.05, 0.1, 0.2, -0.15])
    belief = np.array([0.2, 0.5, 0.3])
    command, assist = _command(AssistanceController(THREE_GOALS, SCALING, alpha=0.0),
                               np.array([0.1, 0.1, 0.1]), user, belief)
    np.testing.assert_array_equal(command, user)
    np.testing.assert_array_equal(assist, np.zeros(6))
    full = np.array([0.4, 0.4, 0.4, 0.2, 0.2, 0.2])
    command, _ = _command(AssistanceController(THREE_GOALS, SCALING), np.zeros(3), full, belief)
    assert np.all(np.abs(command) <= SCALING)


def test_predict_then_act_waits_for_a_clear_leader():
    np.testing.assert_array_equal(predict_then_act_belief(np.array([0.5, 0.3, 0.2])), [0, 0, 0])
    np.testing.assert_array_equal(predict_then_act_belief(np.array([0.75, 0.2, 0.05])), [1, 0, 0])
    dut = AssistanceController(THREE_GOALS, SCALING, "predict_then_act")
    user = np.array([0, 0, 0, 0.05, 0, 0])
    command, _ = _command(dut, np.zeros(3), user, np.array([0.5, 0.3, 0.2]))
    np.testing.assert_array_equal(command, user)
    command, _ = _command(dut, np.zeros(3), user, np.array([0.1, 0.85, 0.05]))
    assert command[4] > 0.05  # pulled toward goal 1 at +y


def test_oracle_ignores_the_user_and_heads_for_the_true_goal():
    dut = AssistanceController(THREE_GOALS, SCALING, "oracle", true_goal=2)
    command, _ = _command(dut, np.zeros(3), np.array([0, 0, 0, 0.2, 0, 0]), np.full(3, 1 / 3))
    # It lines up first, at the pre-grasp 8 cm back along the target's approach axis (+z here),
    # (−0.5, 0, −0.08): 40/m of error saturates both axes at the joystick's 0.2 m/s.
    np.testing.assert_allclose(command, [0, 0, 0, -0.2, 0, -0.2], atol=1e-12)


def test_goal_evaluator_serves_the_evaluation_of_goal_policy():
    from drake_sa.autonomy.systems.goal_evaluator import GoalEvaluator

    dut = GoalEvaluator(THREE_GOALS)
    context = dut.CreateDefaultContext()
    X_WE = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.1, 0.2, 0.0])
    twist = np.array([0.0, 0.0, 0.1, 0.1, 0.0, 0.0])
    dut.GetInputPort("X_WE").FixValue(context, X_WE)
    dut.GetInputPort("V_WE_user").FixValue(context, twist)
    got = dut.GetOutputPort("goal_evaluation").Eval(context)
    want = _evaluation(X_WE, twist)
    for field in ("V", "Q", "Q_idle", "action"):
        np.testing.assert_array_equal(getattr(got, field), getattr(want, field))


# --- The user's override -----------------------------------------------------------------------

def test_kept_share_by_hand():
    u = np.array([0, 0, 0, 0.1, 0, 0])            # half deflection in +x
    assert kept_share(u, u, SCALING) == pytest.approx(1.0, abs=1e-15)
    assert kept_share(u, np.zeros(6), SCALING) == pytest.approx(0.0, abs=1e-15)
    assert kept_share(u, -u, SCALING) == pytest.approx(-1.0, abs=1e-15)
    # What the command adds across the push does not count: (0.1·0.1)/(0.1²) in m/s.
    assert kept_share(u, [0, 0, 0, 0.1, 0.2, 0], SCALING) == pytest.approx(1.0, abs=1e-15)
    # Joystick units: 0.2 rad/s of yaw is half deflection, like 0.1 m/s. u = (½ yaw, ½ x);
    # c = (¼ yaw, ½ x) keeps (¼·½ + ½·½)/(½² + ½²) = 0.75.
    u = np.array([0, 0, 0.2, 0.1, 0, 0])
    assert kept_share(u, [0, 0, 0.1, 0.1, 0, 0], SCALING) == pytest.approx(0.75, abs=1e-15)
    assert np.isnan(kept_share(np.zeros(6), u, SCALING))


def test_a_push_is_held_on_its_axes_after_the_user_lets_go():
    push, age = np.zeros(6), np.full(6, np.inf)
    x_push = np.array([0.0, 0.0, 0.0, -0.1, 0.0, 0.0])
    push, age = held_push(push, age, x_push, 0.025, 2.0)
    np.testing.assert_array_equal(push, x_push)
    # A mode switch: z pushed now; x's push is held, 0.025 s older per tick ...
    z_push = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.05])
    for _ in range(80):                               # 2 s
        push, age = held_push(push, age, z_push, 0.025, 2.0)
    np.testing.assert_array_equal(push, [0, 0, 0, -0.1, 0, 0.05])
    assert age[3] == pytest.approx(2.0, abs=1e-9) and age[5] == 0.0
    # ... and dropped once older than 2 s.
    push, age = held_push(push, age, z_push, 0.025, 2.0)
    np.testing.assert_array_equal(push, z_push)


def test_the_override_clock_and_the_share_it_leaves():
    params = OverrideParams()                      # onset 0.3 s, full 0.8 s, release 0.5/s
    clock, shares = 0.0, []
    for _ in range(40):                            # 1 s of opposition at 40 Hz
        clock = override_clock(clock, True, 0.025, params)
        shares.append(assistance_share(clock, params))
    # The share is 1 through 0.3 s, (0.8 − t)/0.5 after, 0 from 0.8 s; the clock stops at 0.8.
    assert shares[11] == 1.0                                        # t = 0.3 s
    assert shares[19] == pytest.approx((0.8 - 0.5) / 0.5, abs=1e-12)   # t = 0.5 s
    assert shares[31:] == [0.0] * 9 and clock == pytest.approx(0.8, abs=1e-12)
    # Released, it runs back at half speed: 0.25 s later the clock is at 0.675 (share 0.25) ...
    for _ in range(10):
        clock = override_clock(clock, False, 0.025, params)
    assert assistance_share(clock, params) == pytest.approx(0.25, abs=1e-12)
    # An idle user (no push) holds the clock: the assistance does not come back in a rest ...
    assert override_clock(clock, None, 5.0, params) == clock
    # ... and is whole again after 1 s of pushes it goes along with, never below a clock of 0.
    for _ in range(400):
        clock = override_clock(clock, False, 0.025, params)
    assert clock == 0.0 and assistance_share(clock, params) == 1.0
    assert assistance_share(0.8, None) == 1.0
    with pytest.raises(ValueError, match="onset_s < full_s"):
        OverrideParams(onset_s=0.8, full_s=0.8)


def _step_controller(dut, context, steps):
    for _ in range(steps):
        context.get_mutable_discrete_state().SetFrom(dut.EvalUniquePeriodicDiscreteUpdate(context))


def _pushing_against_goal_0(dut):
    """The belief sure of goal 0 at +x; the user, 10 cm short of it, pushing gently (a quarter
    deflection, 0.05 m/s) for goal 2 at −x. The assistance pulls at its far-field 2.45/40 =
    0.061 m/s in +x, more than the push: the hand would creep back toward goal 0."""
    context = dut.CreateDefaultContext()
    X_WE = RigidTransform(RotationMatrix(I3), [0.4, 0.0, 0.0])
    user = np.array([0, 0, 0, -0.05, 0, 0])
    dut.GetInputPort("X_WE").FixValue(context, X_WE)
    dut.GetInputPort("V_WE_user").FixValue(context, user)
    dut.GetInputPort("belief").FixValue(context, np.array([1.0, 0.0, 0.0]))
    dut.GetInputPort("goal_evaluation").FixValue(context, _evaluation(X_WE, user))
    return context, user


def test_the_assistance_yields_to_a_user_who_keeps_pushing_against_it():
    dut = AssistanceController(THREE_GOALS, SCALING)
    context, user = _pushing_against_goal_0(dut)
    command = dut.GetOutputPort("V_WE_command")
    share = dut.GetOutputPort("assistance_share")
    policy = command.Eval(context).copy()
    np.testing.assert_allclose(policy, [0, 0, 0, -0.05 + 2.45 / 40, 0, 0], atol=1e-12)
    assert kept_share(user, policy, SCALING) < 0.0 and share.Eval(context)[0] == 1.0
    _step_controller(dut, context, 12)            # 0.3 s: a correction, not yet an override
    np.testing.assert_array_equal(command.Eval(context), policy)
    _step_controller(dut, context, 20)            # 0.8 s: the user drives alone
    assert share.Eval(context)[0] == 0.0
    np.testing.assert_array_equal(command.Eval(context), user)
    np.testing.assert_array_equal(dut.GetOutputPort("V_WE_assist").Eval(context), np.zeros(6))
    # The user lets go: resting, they keep the arm (a mode switch, a pause) ...
    dut.GetInputPort("V_WE_user").FixValue(context, np.zeros(6))
    _step_controller(dut, context, 80)
    assert share.Eval(context)[0] == 0.0
    # ... and pushing along with the assistance (toward goal 0) brings it back within a second.
    dut.GetInputPort("V_WE_user").FixValue(context, -user)
    _step_controller(dut, context, 40)           # the clock back from 0.8 to 0.3
    assert share.Eval(context)[0] == pytest.approx(1.0, abs=1e-12)


def test_without_the_override_and_for_the_oracle_the_assistance_never_yields():
    for dut in (AssistanceController(THREE_GOALS, SCALING, override=None),
                AssistanceController(THREE_GOALS, SCALING, "oracle", true_goal=0)):
        context, _ = _pushing_against_goal_0(dut)
        policy = dut.GetOutputPort("V_WE_command").Eval(context).copy()
        simulator = Simulator(dut, context)
        simulator.AdvanceTo(2.0)                  # 80 ticks of opposition
        np.testing.assert_array_equal(dut.GetOutputPort("V_WE_command").Eval(context), policy)
        assert dut.GetOutputPort("assistance_share").Eval(context)[0] == 1.0
