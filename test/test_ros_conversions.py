"""Thruster JointStates through the one conversion module (message types only, no rclpy.init).

A thruster_state message built by ``thruster_state_msg`` reads back through
``thruster_state_from_msg`` as its stamp, angles and thrusts, whatever the order
of its joints; a message missing a thruster's joint is a ValueError naming it.
"""

import numpy as np
import pytest

from auv_reconfig.ros import conversions as cv

NAMES = ('t1', 't2', 't3')


def _msg():
    return cv.thruster_state_msg(1_234_567_890, NAMES, [0.1, 0.2, 0.3], [-0.1, 0.0, 0.1],
                                 [0.0] * 3, [0.0] * 3, [10.0, 20.0, 30.0], [1.0, -2.0, 3.0])


def test_a_thruster_state_reads_back():
    stamp, az, el, thrust = cv.thruster_state_from_msg(_msg(), NAMES)
    assert stamp == 1_234_567_890
    np.testing.assert_allclose(az, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(el, [-0.1, 0.0, 0.1])
    np.testing.assert_allclose(thrust, [1.0, -2.0, 3.0])


def test_the_joints_order_does_not_matter():
    msg = _msg()
    order = list(reversed(range(len(msg.name))))
    msg.name = [msg.name[i] for i in order]
    for key in ('position', 'velocity', 'effort'):
        values = list(getattr(msg, key))
        setattr(msg, key, [values[i] for i in order])
    _, az, _, thrust = cv.thruster_state_from_msg(msg, NAMES)
    np.testing.assert_allclose(az, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(thrust, [1.0, -2.0, 3.0])


def test_a_missing_joint_is_named():
    with pytest.raises(ValueError, match='t4'):
        cv.thruster_state_from_msg(_msg(), (*NAMES, 't4'))
