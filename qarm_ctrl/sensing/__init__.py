"""Sensors with seeded noise and the state estimators that read them (issue 12).

:mod:`~qarm_ctrl.sensing.sensors` defines the gyro, accelerometer, position fix,
heading and joint encoder and draws their errors per sample;
:mod:`~qarm_ctrl.sensing.estimators` holds the attitude complementary filter and the
position/velocity Kalman filter, each also a linear block (its hover linearisation)
with named signals; :mod:`~qarm_ctrl.sensing.discrete` discretises a continuous block.
Conventions and the plan for the closed loop: docs/sensing.md.
"""

from qarm_ctrl._lazy import attach

# Public name -> the submodule defining it; imported on first use (qarm_ctrl/_lazy.py).
__getattr__, __dir__, __all__ = attach(__name__, {
    "Gyro": "sensors",
    "Accelerometer": "sensors",
    "PositionFix": "sensors",
    "Heading": "sensors",
    "JointEncoder": "sensors",
    "SensorSuite": "sensors",
    "SensorStream": "sensors",
    "POSITION_PRESETS": "sensors",
    "SENSOR_KEYS": "sensors",
    "sensor_rng": "sensors",
    "ComplementaryFilter": "estimators",
    "PositionKalmanFilter": "estimators",
    "EstimatorConfig": "config",
    "ESTIMATOR_KEYS": "config",
    "accelerometer_angles": "estimators",
    "world_acceleration": "estimators",
    "measurement_block": "measurement",
    "discretize": "discrete",
    "white_noise_std": "sensors",
})
