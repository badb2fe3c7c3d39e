"""Local control's mathematical core: kinematic trees, kinematics, IK and dynamics.

Pure numpy (no I/O, no clock).  See ``docs/local-control.md`` for the conventions
(frames, Jacobian layout ``[linear; angular]``, SI units) and the ``kinematics:`` YAML schema.
Every computation broadcasts over leading batch dimensions (``q`` of shape ``(N, n)``).
"""

from motiond.controllers.local.dynamics import (
    Wrench,
    bias_torques,
    coriolis_torques,
    external_joint_torques,
    forward_dynamics,
    gravity_torques,
    inverse_dynamics,
    passive_torques,
)
from motiond.controllers.local.energy import kinetic_energy, potential_energy, total_energy
from motiond.controllers.local.finite_differences import sampled_acceleration, sampled_velocity
from motiond.controllers.local.ik import prepare_restarts, solve_ik
from motiond.controllers.local.ik_tasks import (
    FrameTask,
    IKOptions,
    IKResult,
    IKStatus,
    thesis_residual,
)
from motiond.controllers.local.inertia import Inertia, box_inertia, parallel_axis
from motiond.controllers.local.integrators import TorqueInput, rk4_step, semi_implicit_euler_step
from motiond.controllers.local.joint import (
    BASE,
    Frame,
    Friction,
    Joint,
    JointCharacteristics,
    JointKind,
    JointLimits,
    ModelError,
)
from motiond.controllers.local.kinematics import (
    Kinematics,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
    frame_poses,
    frames_jacobian,
)
from motiond.controllers.local.loader import load_kinematics
from motiond.controllers.local.mass_matrix import mass_matrix
from motiond.controllers.local.model import KinematicModel
from motiond.controllers.local.placement import Placement

__all__ = [
    "BASE",
    "Frame",
    "FrameTask",
    "Friction",
    "IKOptions",
    "IKResult",
    "IKStatus",
    "Inertia",
    "Joint",
    "JointCharacteristics",
    "JointKind",
    "JointLimits",
    "KinematicModel",
    "Kinematics",
    "ModelError",
    "Placement",
    "TorqueInput",
    "Wrench",
    "bias_torques",
    "box_inertia",
    "coriolis_torques",
    "external_joint_torques",
    "forward_dynamics",
    "forward_kinematics",
    "frame_jacobian",
    "frame_pose",
    "frame_poses",
    "frames_jacobian",
    "gravity_torques",
    "inverse_dynamics",
    "kinetic_energy",
    "load_kinematics",
    "mass_matrix",
    "parallel_axis",
    "passive_torques",
    "potential_energy",
    "prepare_restarts",
    "rk4_step",
    "sampled_acceleration",
    "sampled_velocity",
    "semi_implicit_euler_step",
    "solve_ik",
    "thesis_residual",
    "total_energy",
]
