"""The KUKA FRI adapter on a double of lbr-stack's pyfri (tests/fri_double.py): the laws reach the report's goals
through FRI's callbacks on either engine, from q alone; commands only in COMMANDING_ACTIVE at a good connection;
a bad order of states, a late cycle and a non-float32 array are refused with clear errors."""

from __future__ import annotations

import fri_double as fri
import numpy as np
import pytest

from baselines import make_controller
from baselines.robot import SafetyLimits
from baselines.robot.fri import float32_array, import_pyfri, lbr_client_class
from iiwa_env.robots import IIWA14, RobotModel

GOALS = np.array([[0.7, 0.2, 0.7], [0.3, 0.5, 0.9]])
S = fri.ESessionState
Q = fri.EConnectionQuality


def fri_states(active_samples: int, *extra: fri.Phase) -> list[fri.Phase]:
    """FRI's states in order up to COMMANDING_ACTIVE for `active_samples` samples, then `extra`."""
    return [
        fri.Phase(S.MONITORING_WAIT, 3),
        fri.Phase(S.MONITORING_READY, 5),
        fri.Phase(S.COMMANDING_WAIT, 5),
        fri.Phase(S.COMMANDING_ACTIVE, active_samples),
        *extra,
    ]


def client(law: str = "impedance", robust: bool = False, deadlines=(5.0, 10.0)):
    controller = make_controller(law, robot="iiwa14", control_freq=1000, gravity_by_robot=True, robust=robust)
    return lbr_client_class(fri)(
        controller, SafetyLimits(IIWA14, position_margin_rad=0.01), goals=GOALS, deadlines_s=deadlines
    )


def assert_ramps_to_zero(sent: np.ndarray, step_nm: float = 5.0) -> None:
    """From the last torque before a stop: each joint's overlay moves toward zero by at most the loop's rate
    (5000 N m/s, 5 N m per 1 ms cycle), never away from it, reaches zero and stays there."""
    assert np.any(sent[0] != 0.0)  # the stop came while a torque acted
    steps = np.diff(sent, axis=0)
    assert np.all(np.abs(steps) <= step_nm + 1e-3) and np.all(np.abs(sent[1:]) <= np.abs(sent[:-1]) + 1e-6)
    zero = np.flatnonzero(np.all(sent == 0.0, axis=1))
    assert zero.size and np.all(sent[zero[0] :] == 0.0) and zero[0] < 60


def run(app: fri.ClientApplication) -> int:
    steps = 0
    assert app.connect(30200)
    while app.step():
        steps += 1
    app.disconnect()
    return steps


@pytest.mark.parametrize(
    ("backend", "law", "robust"), [("pybullet", "impedance", False), ("mujoco", "joint_pd_ik", True)]
)
def test_a_law_reaches_the_report_goals_through_fris_callbacks_from_q_alone(backend, law, robust):
    lbr = client(law, robust)
    app = fri.ClientApplication(lbr, fri_states(10_000, fri.Phase(S.COMMANDING_WAIT, 2)), backend=backend)
    run(app)
    q = app.robot.sim.joint_state()[0]
    assert lbr.error is None and lbr.commands == 10_000
    assert np.linalg.norm(RobotModel(IIWA14).fk(q) - GOALS[1]) < 1e-3
    sent = np.array(app.robot.torques_sent)
    assert np.all(sent[:5] == 0.0) and np.any(sent[5:] != 0.0)  # nothing but zeros while waiting for commands
    assert lbr.robotCommand().torque.dtype == np.float32 and lbr.robotCommand().joint_position.dtype == np.float32


def test_a_connection_below_good_stops_the_loop_and_the_overlay_ramps_to_zero():
    lbr = client()
    phases = fri_states(200, fri.Phase(S.COMMANDING_ACTIVE, 50, quality=Q.FAIR), fri.Phase(S.COMMANDING_ACTIVE, 50))
    app = fri.ClientApplication(lbr, phases)
    run(app)
    sent = np.array(app.robot.torques_sent)[5:]  # after COMMANDING_WAIT
    assert np.any(sent[:200] != 0.0)
    assert_ramps_to_zero(sent[199:])
    assert "quality fell to FAIR, below GOOD" in str(lbr.error)


def test_a_jump_in_the_session_states_is_refused():
    lbr = client()
    phases = [fri.Phase(S.MONITORING_WAIT, 2), fri.Phase(S.COMMANDING_ACTIVE, 5)]
    app = fri.ClientApplication(lbr, phases)
    with pytest.raises(
        ValueError, match="went from MONITORING_WAIT to COMMANDING_ACTIVE: states change one step at a time"
    ):
        run(app)


def test_a_late_cycle_stops_the_loop_and_the_overlay_ramps_to_zero():
    lbr = client()
    app = fri.ClientApplication(lbr, fri_states(100, fri.Phase(S.COMMANDING_ACTIVE, 100, late_ms=5.0)))
    run(app)
    assert lbr.error is not None and "watchdog" in str(lbr.error)
    sent = np.array(app.robot.torques_sent)[5:]
    assert np.any(sent[:100] != 0.0)
    assert_ramps_to_zero(sent[99:])


def test_only_float32_arrays_reach_fri():
    assert float32_array("torque", np.zeros(7, dtype=np.float32), 7).dtype == np.float32
    with pytest.raises(ValueError, match="torque must be a float32 array for FRI, got dtype float64"):
        float32_array("torque", np.zeros(7), 7)
    with pytest.raises(ValueError, match="torque must be 7 finite numbers"):
        float32_array("torque", np.full(7, np.nan, dtype=np.float32), 7)
    with pytest.raises(TypeError, match="float32"):  # the double refuses as pyfri does
        fri.LBRCommand().setTorque(np.zeros(7))


def test_without_pyfri_the_import_names_where_to_get_it():
    try:
        import pyfri  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="lbr-stack's pyfri"):
            import_pyfri()
    else:
        assert import_pyfri() is not None
