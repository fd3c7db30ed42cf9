"""The vehicle model: kinematics, the paper's Newton-Euler recursion, the exact
coupled dynamics (Kane's method, compiled), the python-control plant and the rotors."""

from qarm_ctrl._lazy import attach

# Public name -> the submodule defining it; imported on first use (qarm_ctrl/_lazy.py).
__getattr__, __dir__, __all__ = attach(__name__, {
    "STATE_NAMES": "kinematics",
    "INPUT_NAMES": "coupled",
    "PRESCRIBED_INPUT_NAMES": "coupled",
    "PLANT_OUTPUT_NAMES": "plant",
    "rotation_zyx": "kinematics",
    "euler_rate_matrix": "kinematics",
    "dh_transform": "kinematics",
    "arm_transforms": "kinematics",
    "arm_points": "kinematics",
    "arm_kinematics": "kinematics",
    "end_effector_position": "kinematics",
    "system_com": "kinematics",
    "linear_momentum": "kinematics",
    "angular_momentum": "kinematics",
    "kinetic_energy": "kinematics",
    "potential_energy": "kinematics",
    "ReactionWrench": "newton_euler",
    "reaction_wrench": "newton_euler",
    "newton_euler_wrench": "newton_euler",
    "quadrotor_residual": "newton_euler",
    "mass_matrix_forcing": "coupled",
    "state_derivative": "coupled",
    "prescribed_state_derivative": "coupled",
    "dynamics_jacobians": "coupled",
    "plant_iosys": "plant",
    "rotor_iosys": "rotors",
    "wrench_kernel": "rotors",
    "ROTOR_STATE_NAMES": "rotors",
    "ROTOR_COMMAND_NAMES": "rotors",
})
