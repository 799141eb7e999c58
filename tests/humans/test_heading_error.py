"""The joystick user's deviations correlated in time: the Ornstein–Uhlenbeck heading error and
the first move that clears the hand (drake_sa.humans.joystick_user), and that both are off by
default, leaving today's user exactly as it was."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix

from drake_sa.autonomy.approach import approach_aim, best_target
from drake_sa.common.rotations import apply_twist
from drake_sa.common.seeding import random_stream
from drake_sa.humans.joystick import joystick_scaling
from drake_sa.humans.joystick_user import (
    CLEAR_MODE,
    FULL_GROUPS,
    INITIAL_MODE,
    NO_MODE,
    UserStepState,
    decide_deflection,
    ou_decay,
    ou_initial,
    ou_step,
    saturate,
    scripted_deflection,
    turn_translation,
)
from drake_sa.sim.scenario import ScenarioError, UserConfig, load_scenario
from drake_sa.sim.scenario import validate_scenario as validate
from tests.humans.test_user_model import X_START, outputs_over, user_system

SCALING = joystick_scaling(0.2, 0.4)
DT = 0.025


# --- The Ornstein–Uhlenbeck step -------------------------------------------------------------

def test_ou_step_by_hand():
    # σ = 0.2, τ = 0.5 s, dt = 25 ms: a = e^(−0.05) = 0.951229424500714,
    # √(1 − a²) = √(1 − e^(−0.1)) = √0.0951625819640404 = 0.30848433017585
    assert ou_decay(DT, 0.5) == pytest.approx(0.951229424500714, abs=1e-15)
    assert ou_step(0.5, DT, 0.5, 0.2, 0.0) == pytest.approx(0.5 * 0.951229424500714, abs=1e-15)
    assert ou_step(0.0, DT, 0.5, 0.2, 1.0) == pytest.approx(0.2 * 0.30848433017585, abs=1e-10)
    assert ou_step(0.1, DT, 0.5, 0.2, -2.0) == pytest.approx(
        0.1 * 0.951229424500714 - 2.0 * 0.2 * 0.30848433017585, abs=1e-10)
    # Vectorised: every entry is its own process.
    np.testing.assert_allclose(ou_step(np.array([0.5, 0.0]), DT, 0.5, 0.2, np.array([0.0, 1.0])),
                               [0.4756147122503570, 0.06169686603517], atol=1e-10)
    np.testing.assert_array_equal(ou_initial(0.2, np.array([1.0, -0.5])), [0.2, -0.1])


def test_ou_keeps_the_stationary_variance_sigma_squared():
    sigma, tau, chains = 0.2, 0.5, 200_000
    rng = np.random.default_rng(0)
    x = ou_initial(sigma, rng.standard_normal(chains))
    for _ in range(100):
        x = ou_step(x, DT, tau, sigma, rng.standard_normal(chains))
    se = sigma**2 * math.sqrt(2.0 / chains)  # SE of a Gaussian sample variance
    print(f"stationary variance {x.var():.6f} (σ² = 0.04, SE {se:.6f})")
    assert abs(x.var() - sigma**2) < 3.5 * se
    assert abs(x.mean()) < 3.5 * sigma / math.sqrt(chains)
    # From x = 0 the variance after n steps is σ²·(1 − a^(2n)): 0.04·(1 − e^(−1)) at n = 10.
    x = np.zeros(chains)
    for _ in range(10):
        x = ou_step(x, DT, tau, sigma, rng.standard_normal(chains))
    expected = 0.04 * (1.0 - math.exp(-1.0))  # 0.025285...
    assert abs(x.var() - expected) < 3.5 * expected * math.sqrt(2.0 / chains)


@pytest.mark.parametrize("lag, expected", [(1, 0.951229424500714), (4, math.exp(-0.2)),
                                           (20, math.exp(-1.0)), (40, math.exp(-2.0))])
def test_ou_autocorrelation_at_lag_k_is_exp_of_minus_k_dt_over_tau(lag, expected):
    sigma, tau, chains = 0.3, 0.5, 100_000
    rng = np.random.default_rng(lag)
    x0 = ou_initial(sigma, rng.standard_normal(chains))
    x = x0
    for _ in range(lag):
        x = ou_step(x, DT, tau, sigma, rng.standard_normal(chains))
    rho = np.corrcoef(x0, x)[0, 1]
    se = (1.0 - expected**2) / math.sqrt(chains)  # SE of a correlation coefficient
    print(f"lag {lag}: {rho:.5f}, e^(−k·dt/τ) = {expected:.5f} (SE {se:.5f})")
    assert abs(rho - expected) < 4.0 * se + 1e-4


# --- The turn ----------------------------------------------------------------------------------

def test_turn_translation_turns_the_translation_only_and_keeps_its_norm():
    u = np.array([0.1, -0.2, 0.3, 1.0, 0.0, 0.0])
    turned = turn_translation(u, [0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(turned, [0.1, -0.2, 0.3, 0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(u, [0.1, -0.2, 0.3, 1.0, 0.0, 0.0])  # not modified
    # A rotation about the direction pushed turns nothing.
    np.testing.assert_allclose(turn_translation(u, [0.4, 0.0, 0.0]), u, atol=1e-15)
    # Small turns: the angle off is |θ⊥|, the norm stays.
    v = turn_translation(u, [0.0, 0.03, 0.04])
    assert np.linalg.norm(v[3:]) == pytest.approx(1.0, abs=1e-15)
    assert math.acos(v[3]) == pytest.approx(0.05, abs=1e-12)
    # Broadcasts over stacks.
    many = turn_translation(np.tile(u, (2, 1)), [[0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(many, [turned, u], atol=1e-15)


# --- Off by default: today's user, the same numbers --------------------------------------------

P_GOLDEN = np.array([[0.5, 0.0, 0.2], [0.55, 0.05, 0.2]])
R_GOLDEN = np.stack([np.eye(3), RotationMatrix.MakeZRotation(0.5).matrix()])


def closed_loop(config: UserConfig, seed: int, steps: int = 400) -> np.ndarray:
    """The user's deflections (steps, 6) on a kinematic hand (the pose follows the twist
    exactly), as JoystickUserModel decides them: the step's own streams, no reaction delay."""
    user = config
    p = np.array([0.2, 0.1, 0.45])
    R = RollPitchYaw(0.4, 0.0, 0.0).ToRotationMatrix().matrix()
    state = UserStepState(mode=INITIAL_MODE if user.modal else NO_MODE,
                          heading=float(ou_initial(user.heading_sigma, random_stream(
                              seed, "joystick_user/heading/initial").standard_normal())))
    rows = []
    for step in range(steps):
        i = best_target(p, R, P_GOLDEN, R_GOLDEN)
        aim = approach_aim(p, R, P_GOLDEN[i], R_GOLDEN[i], user.approach_standoff)
        noise = random_stream(seed, f"joystick_user/heading/{step}").standard_normal()
        u, state = decide_deflection(state, p, R, aim, R_GOLDEN[i], step * DT, DT, user,
                                     random_stream(seed, f"joystick_user/{step}"), SCALING,
                                     heading_noise=noise)
        rows.append(u)
        p, R = apply_twist(p, R, u * SCALING, DT)
    return np.array(rows)


def fingerprint(a: np.ndarray) -> np.ndarray:
    """A few numbers that any change of the user's decisions moves: per column, the sum and
    the sum of magnitudes over the run, and the rows at a quarter, half and three quarters."""
    a = np.asarray(a, dtype=float)
    n = len(a)
    return np.concatenate([a.sum(axis=0), np.abs(a).sum(axis=0), a[n // 4], a[n // 2],
                           a[3 * n // 4]])


#: The deflections' fingerprints with the heading error and the first move off, closed_loop(
#: config, seed 7) per user and the LeafSystem's outputs (recorded with the lock's numpy, whose
#: random streams they depend on). One changed decision of the 400 moves a sum by ~0.1 and a row
#: by up to 1; a relative error of 1e-15 injected into every step of the kinematic hand (what
#: another CPU or BLAS does to the last bits) moves them by at most 4e-12: hence 1e-6.
GOLDEN: dict[str, list[float]] = {
    "default": [
        -39.9079625152, -0.0616102268556, 0.255461025543, 59.9633987435, -19.8318450149,
        -50.010328186, 51.7533276707, 23.9564940633, 24.0782529929, 71.1984494457, 42.9687647775,
        84.8591163451, -0.081118076222, -0.0555631650903, -0.0359618927418, 0.373815642039,
        -0.127422659564, -0.0557729348413, -0.103212522415, 0.080818252418, 0.0240224590728,
        0.0115825153135, 0.0741716605303, 0.0309273334875, 0.0069629434698, 0.0450761704909,
        -0.0510748294677, 0.0534089852997, 0.0602287604044, -0.030885165839
    ],
    "modal": [
        -20.1252048648, -0.563739520883, 1.86915166909, 58.7888121888, -19.3123835573,
        -53.0494913988, 20.1252048648, 5.8731326311, 22.9909964813, 58.9473822847, 23.3631227206,
        77.0639659326, 0, 0, 0, 0, 0, 0, 0, 0, 0.0152661219468, 0, 0, -0.240946894955, 0, 0, 0, 0,
        0, 0
    ],
    "pauses": [
        -40.0002087823, -0.638967082527, 1.74069388573, 60.092678555, -19.6548991412,
        -51.1367188091, 65.0483416651, 54.9899238153, 49.022718698, 83.9819992448, 72.5732398543,
        92.9350873895, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0095452939287, 0.202968109417,
        -0.229423006751, 0.434475119929, 0.425714595089, 0.0512408663903
    ],
    "system": [
        0.977579346806, -0.179011332998, -19.1205609324, 16.9949375594, 1.07386168607,
        -15.8176315042, 0, -40, 5.32812581574, 3.92449702641, 19.1205609324, 16.9949375594,
        6.62066681033, 15.8176315042, 0, 40, -0.227409903345, 0.0881397920016, -0.804971398629,
        0.53525317445, -0.482586969187, -0.693263194185, 0, -1, 0.323054932495, -0.186880935147,
        -0.733431432867, 0.926184783148, -0.132914062349, -0.203018184186, 0, -1, 0, 0, 0, 0, 0, 0,
        0, -1
    ],
}
GOLDEN_USERS = {"default": UserConfig(), "modal": UserConfig(modal=True),
                "pauses": UserConfig(pause_rate=2.0, rationality=3.0, noise=0.2)}
GOLDEN_TOLERANCE = 1e-6


@pytest.mark.parametrize("name", sorted(GOLDEN_USERS))
def test_zero_amplitude_gives_todays_deflections(name):
    config = GOLDEN_USERS[name]
    assert (config.heading_sigma, config.clear_time) == (0.0, 0.0)  # off by default
    first = closed_loop(config, 7)
    # Deterministic: the same seed, run again in this process, gives the same numbers.
    np.testing.assert_array_equal(closed_loop(config, 7), first)
    np.testing.assert_allclose(fingerprint(first), GOLDEN[name], rtol=0, atol=GOLDEN_TOLERANCE)
    # Off whatever the time constant, and the heading noise passed in is not used.
    np.testing.assert_array_equal(closed_loop(dataclasses.replace(config, heading_tau=7.0), 7),
                                  first)


def test_zero_amplitude_system_gives_todays_outputs():
    times = np.arange(1, 41) * DT + 0.01
    config = UserConfig(kind="noisy", pause_rate=2.0)
    out = outputs_over(user_system(config, seed=3), X_START, times)
    np.testing.assert_array_equal(outputs_over(user_system(config, seed=3), X_START, times), out)
    np.testing.assert_allclose(fingerprint(out), GOLDEN["system"], rtol=0,
                               atol=GOLDEN_TOLERANCE)


def test_without_a_heading_error_the_state_keeps_zero_heading():
    user = UserConfig()
    state = UserStepState()
    for step in range(5):
        _, state = decide_deflection(state, X_START.translation(), np.eye(3),
                                     P_GOLDEN[0], R_GOLDEN[0], step * DT, DT, user,
                                     random_stream(0, f"joystick_user/{step}"), SCALING,
                                     heading_noise=1.0)
    assert state.heading == 0.0


# --- With a heading error ------------------------------------------------------------------------

def ideal(**changes) -> UserConfig:
    """No Boltzmann, noise, delay, pauses or line-up: only what a test turns on."""
    return dataclasses.replace(UserConfig(rationality=math.inf, noise=0.0, reaction_time=0.0,
                                          pause_rate=0.0, approach_standoff=0.0), **changes)


def test_the_heading_error_steps_every_decision_and_turns_the_chosen_deflection():
    user = ideal(heading_sigma=0.3, heading_tau=0.8, pause_rate=5.0)
    p, R = X_START.translation(), X_START.rotation().matrix()
    heading = 0.1
    state = UserStepState(heading=heading)
    for step in range(40):
        z = random_stream(1, f"h/{step}").standard_normal()
        u, state = decide_deflection(state, p, R, P_GOLDEN[0], R_GOLDEN[0], step * DT, DT, user,
                                     random_stream(1, f"u/{step}"), SCALING, heading_noise=z)
        heading = ou_step(heading, DT, 0.8, 0.3, z)
        assert state.heading == heading  # paused or not
        if np.any(u):
            scripted = scripted_deflection(p, R, P_GOLDEN[0], R_GOLDEN[0], 10.0, 4.0)
            np.testing.assert_allclose(u, turn_translation(scripted, [0.0, 0.0, heading]),
                                       atol=1e-15)
            # About the vertical: the horizontal part turns by the heading, the vertical stays.
            assert u[5] == pytest.approx(scripted[5], abs=1e-15)
            turned = math.atan2(u[4], u[3]) - math.atan2(scripted[4], scripted[3])
            assert math.remainder(turned - heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="heading_noise"):
        decide_deflection(UserStepState(), p, R, P_GOLDEN[0], R_GOLDEN[0], 0.0, DT, user,
                          random_stream(1, "u"), SCALING)


def angle_trace(config: UserConfig, seed: int = 0, steps: int = 4000) -> np.ndarray:
    """Signed angle [rad] of the pushed translation to the ideal direction, each decision, in
    the horizontal plane (+ to the left, about +z; NaN when the user pushes nothing level), with
    the hand held level with its target 0.67 m away (the ideal is constant, and in a modal
    user's x-y mode)."""
    user = config
    p, p_T = np.array([0.2, 0.0, 0.4]), np.array([0.8, 0.3, 0.4])
    ideal = math.atan2(p_T[1] - p[1], p_T[0] - p[0])
    state = UserStepState(mode=INITIAL_MODE if user.modal else NO_MODE,
                          heading=float(ou_initial(user.heading_sigma, random_stream(
                              seed, "joystick_user/heading/initial").standard_normal())))
    angles = np.full(steps, np.nan)
    for step in range(steps):
        t = step * DT
        noise = random_stream(seed, f"joystick_user/heading/{step}").standard_normal()
        u, state = decide_deflection(state, p, np.eye(3), p_T, np.eye(3), t, DT, user,
                                     random_stream(seed, f"joystick_user/{step}"), SCALING,
                                     heading_noise=noise)
        if t >= user.clear_time and np.any(u[3:5]):
            angles[step] = math.remainder(math.atan2(u[4], u[3]) - ideal, 2 * math.pi)
    return angles


def lag_correlation(angles: np.ndarray, lag: int) -> float:
    a, b = angles[:-lag], angles[lag:]
    both = np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[both], b[both])[0, 1])


def test_the_old_user_is_uncorrelated_tick_to_tick():
    # Why the heading error exists: today's Boltzmann and noise are drawn afresh every tick.
    assert lag_correlation(angle_trace(UserConfig(pause_rate=0.0)), 1) < 0.2


# --- The first move ------------------------------------------------------------------------------

def test_the_first_move_lifts_the_hand_straight_up_then_heads_for_the_goal():
    user = ideal(clear_time=0.5, speed=0.8)
    p, R = X_START.translation(), X_START.rotation().matrix()
    state = UserStepState()
    for t in (0.0, 0.25, 0.475):
        u, state = decide_deflection(state, p, R, P_GOLDEN[0], R_GOLDEN[0], t, DT, user,
                                     random_stream(0, "u"), SCALING)
        np.testing.assert_allclose(u, [0, 0, 0, 0, 0, 0.8], atol=1e-15)
    u, _ = decide_deflection(state, p, R, P_GOLDEN[0], R_GOLDEN[0], 0.5, DT, user,
                             random_stream(0, "u"), SCALING)
    desired = scripted_deflection(p, R, P_GOLDEN[0], R_GOLDEN[0], 10.0, 4.0)
    np.testing.assert_allclose(u, saturate(desired, FULL_GROUPS, 0.8), atol=1e-15)


def test_a_modal_user_switches_to_z_for_the_first_move():
    user = ideal(clear_time=0.5, modal=True, mode_switch_time=0.1)
    p, R = X_START.translation(), X_START.rotation().matrix()
    state = UserStepState(mode=INITIAL_MODE)
    out = []
    for step in range(12):
        u, state = decide_deflection(state, p, R, P_GOLDEN[0], R_GOLDEN[0], step * DT, DT,
                                     user, random_stream(0, "u"), SCALING)
        out.append(u)
        assert state.mode == CLEAR_MODE
    out = np.array(out)
    np.testing.assert_array_equal(out[:4], 0.0)  # the switch: 0.1 s of zero input
    np.testing.assert_allclose(out[4:], np.tile([0, 0, 0, 0, 0, 1.0], (8, 1)), atol=1e-15)


# --- The LeafSystem and the scenario -------------------------------------------------------------

def test_the_system_replays_its_heading_error_from_the_seed():
    config = UserConfig(heading_sigma=0.3, heading_tau=0.5, clear_time=0.1)
    times = np.arange(1, 41) * DT + 0.01
    first = outputs_over(user_system(config, seed=3), X_START, times)
    np.testing.assert_array_equal(outputs_over(user_system(config, seed=3), X_START, times),
                                  first)
    assert not np.array_equal(outputs_over(user_system(config, seed=4), X_START, times), first)
    # The same user without the heading error decides otherwise after the first move.
    plain = outputs_over(user_system(dataclasses.replace(config, heading_sigma=0.0), seed=3),
                         X_START, times)
    assert not np.array_equal(plain[4:, :6], first[4:, :6])
    # The initial heading is the stationary draw of the seed's own stream.
    dut = user_system(config, seed=3)
    heading0 = dut.CreateDefaultContext().get_discrete_state(dut._heading).value()
    np.testing.assert_array_equal(heading0, [0.3 * random_stream(
        3, "joystick_user/heading/initial").standard_normal()])


@pytest.mark.parametrize("field, value, message", [
    ("heading_sigma", -0.1, "user.heading_sigma: must be in [0, 1] rad"),
    ("heading_sigma", 1.5, "user.heading_sigma: must be in [0, 1] rad"),
    ("heading_tau", 0.0, "user.heading_tau: must be in (0, 60] s"),
    ("heading_tau", math.nan, "user.heading_tau: must be in (0, 60] s"),
    ("clear_time", 6.0, "user.clear_time: must be in [0, 5] s"),
])
def test_the_scenario_checks_the_new_numbers(field, value, message):
    good = load_scenario()
    bad = dataclasses.replace(good, user=dataclasses.replace(good.user, **{field: value}))
    with pytest.raises(ScenarioError) as info:
        validate(bad, "s.yaml")
    assert str(info.value).startswith(f"s.yaml: {message}")
    validate(good, "s.yaml")


def test_the_new_fields_are_off_by_default():
    user = UserConfig()
    assert (user.heading_sigma, user.clear_time) == (0.0, 0.0)
    assert not user.has_heading_error
    for name in ("default.yaml", "dense.yaml"):
        from drake_sa.common.paths import DIAGRAMS_DIR

        scenario = load_scenario(DIAGRAMS_DIR / name)
        assert (scenario.user.heading_sigma, scenario.user.clear_time) == (0.0, 0.0)


def test_a_study_can_sweep_the_new_fields():
    from drake_sa.study.plan import parse_sweep

    assert parse_sweep("heading_sigma=0.1,0.2").scope == "user"
    assert parse_sweep("clear_time=0,0.5").values == (0.0, 0.5)
