"""The public batched robot model: kinematics and operational-space dynamics of a 3-RRR.

Every method takes one pose of shape ``(3,)`` or a batch of shape ``(..., 3)`` and returns
arrays with the same leading shape. For one pose per 1 kHz tick use
:meth:`RobotModel.realtime`, which evaluates the same equations far faster.

Examples
--------
>>> from prcontact.robot import RobotModel, symmetric_robot
>>> model = RobotModel(symmetric_robot())
>>> x = [0.05, -0.02, 0.1]                    # m, m, rad
>>> angles = model.inverse_kinematics(x)      # qa, qp, qc (rad)
>>> M_x = model.mass_matrix(x)                # (3, 3)
>>> tau_a = model.actuator_torques(x, model.inverse_dynamics(x, [0.1, 0, 0], [0, 0, 0]))
"""

from __future__ import annotations

import numpy as np

from prcontact.robot import dynamics, kinematics
from prcontact.robot.kinematics import (
    ForwardKinematicsResult,
    JointAngles,
    LegKinematics,
    SingularityMeasure,
)
from prcontact.robot.parameters import RobotParameters, pack


class RobotModel:
    """Analytic model of a planar 3-RRR parallel robot (batched numpy evaluation).

    Parameters
    ----------
    params : RobotParameters
        The robot.
    fk_max_iterations : int
        Most Newton-Raphson iterations of the forward kinematics (docs/sources.md: 10).
    fk_tolerance : float
        Loop-closure tolerance of the forward kinematics (m).
    singular_tolerance : float
        Smallest allowed singularity measure (see :class:`SingularityMeasure`) for both
        kinds of singularity; closer poses raise :class:`~prcontact.errors.SingularPoseError`.
    """

    def __init__(
        self,
        params: RobotParameters,
        *,
        fk_max_iterations: int = 10,
        fk_tolerance: float = 1e-7,
        singular_tolerance: float = 1e-3,
    ) -> None:
        self.params = params
        self.packed = pack(params)
        self.fk_max_iterations = fk_max_iterations
        self.fk_tolerance = fk_tolerance
        self.singular_tolerance = singular_tolerance

    # --- helpers -------------------------------------------------------------------------

    def _legs(
        self, x: np.ndarray, xd: np.ndarray | None = None
    ) -> tuple[LegKinematics, np.ndarray, np.ndarray | None, tuple[int, ...]]:
        legs, batch = kinematics.leg_kinematics(self.packed, x, xd, self.singular_tolerance)
        xf = np.asarray(x, dtype=float).reshape(-1, 3)
        xdf = None if xd is None else np.asarray(xd, dtype=float).reshape(-1, 3)
        return legs, xf, xdf, batch

    def _check_platform(self, legs: LegKinematics, xf: np.ndarray, batch: tuple) -> None:
        measure = kinematics.singularity_measure(self.packed, legs)
        kinematics.check_platform_singularity(measure, xf, batch, self.singular_tolerance)

    @staticmethod
    def _vector(v: np.ndarray | None, n: int, name: str) -> np.ndarray:
        if v is None:
            return np.zeros((n, 3))
        v = np.asarray(v, dtype=float)
        if v.shape[-1:] != (3,):
            raise ValueError(f"{name} must have shape (..., 3), got {v.shape}")
        return np.broadcast_to(v, (n, 3)) if v.ndim == 1 else v.reshape(n, 3)

    # --- kinematics ----------------------------------------------------------------------

    def inverse_kinematics(self, x: np.ndarray) -> JointAngles:
        """Closed-form inverse kinematics in each leg's working mode.

        Parameters
        ----------
        x : array_like
            Platform poses ``[x, y, phi]`` (m, m, rad), shape ``(..., 3)``.

        Returns
        -------
        JointAngles
            ``qa``, ``qp``, ``qc`` (rad), shape ``(..., 3)`` each.

        Raises
        ------
        UnreachablePoseError
            Naming the leg that cannot reach the pose.
        SingularPoseError
            If a leg is stretched or folded.
        """
        legs, xf, _, batch = self._legs(x)
        a = kinematics.joint_angles(self.packed, legs, xf)
        return JointAngles(
            qa=a.qa.reshape(*batch, 3), qp=a.qp.reshape(*batch, 3), qc=a.qc.reshape(*batch, 3)
        )

    def forward_kinematics(
        self,
        qa: np.ndarray,
        qp: np.ndarray | None = None,
        x0: np.ndarray | None = None,
    ) -> ForwardKinematicsResult:
        """Platform pose from the active joint angles by Newton-Raphson.

        The start pose comes from the passive-joint encoders ``qp`` (as on the real robot,
        which resolves the ambiguity of the forward kinematics) or from a previous pose
        ``x0``; one of them is required.

        Parameters
        ----------
        qa : array_like
            Active joint angles (rad), shape ``(..., 3)``.
        qp : array_like, optional
            Measured passive joint angles (rad), same shape.
        x0 : array_like, optional
            Start pose(s), shape ``(..., 3)``; used when ``qp`` is not given.

        Returns
        -------
        ForwardKinematicsResult
            Poses, iterations and loop-closure residuals.

        Raises
        ------
        ForwardKinematicsError
            If Newton-Raphson does not converge within ``fk_max_iterations``.
        """
        if qp is not None:
            x0 = kinematics.pose_from_passive_encoders(self.packed, qa, qp)
        elif x0 is None:
            raise ValueError(
                "forward_kinematics needs a start: pass the passive encoder angles qp or a "
                "previous pose x0"
            )
        return kinematics.forward_kinematics(
            self.packed, qa, x0, self.fk_max_iterations, self.fk_tolerance
        )

    def coupling_points(self, x: np.ndarray) -> np.ndarray:
        """Coupling points ``C_i`` in the world frame (m), shape ``(..., 3, 2)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            One row per leg.
        """
        return kinematics.coupling_points(self.packed, x)

    def elbows(self, qa: np.ndarray) -> np.ndarray:
        """Elbow (passive joint) positions ``E_i`` (m), shape ``(..., 3, 2)``.

        Parameters
        ----------
        qa : array_like
            Active joint angles (rad), shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            One row per leg.
        """
        return kinematics.elbows(self.packed, qa)

    def jacobian_q_x(self, x: np.ndarray) -> np.ndarray:
        """``J_q,x``: all nine joint rates from the platform twist, ``q' = J_q,x x'``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., 9, 3)``, rows ``[qa_1, qp_1, qc_1, qa_2, ..., qc_3]``.
        """
        legs, _, _, batch = self._legs(x)
        return kinematics.stack_joint_jacobian(legs.G).reshape(*batch, 9, 3)

    def jacobian_q_x_dot(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Time derivative of ``J_q,x`` along the twist ``xd``, shape ``(..., 9, 3)``.

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            ``d J_q,x / dt``; ``q'' = J_q,x x'' + J_q,x' x'``.
        """
        legs, _, _, batch = self._legs(x, xd)
        return kinematics.stack_joint_jacobian(legs.G_dot, derivative=True).reshape(*batch, 9, 3)

    def jacobian_qa_x(self, x: np.ndarray) -> np.ndarray:
        """``J_qa,x = J_x,qa^-1``: active joint rates from the twist, shape ``(..., 3, 3)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            ``qa' = J_qa,x x'``.
        """
        legs, _, _, batch = self._legs(x)
        return legs.G[:, :, 0, :].reshape(*batch, 3, 3)

    def jacobian_x_qa(self, x: np.ndarray) -> np.ndarray:
        """``J_x,qa`` with ``x' = J_x,qa qa'`` (seed eq. 2), shape ``(..., 3, 3)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            The Jacobian.

        Raises
        ------
        SingularPoseError
            At or near a platform (type II) singularity.
        """
        legs, xf, _, batch = self._legs(x)
        self._check_platform(legs, xf, batch)
        return np.linalg.inv(legs.G[:, :, 0, :]).reshape(*batch, 3, 3)

    def jacobian_x_qa_dot(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Time derivative of ``J_x,qa``, ``-J_x,qa J_qa,x' J_x,qa``, shape ``(..., 3, 3)``.

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            ``d J_x,qa / dt``.
        """
        legs, xf, _, batch = self._legs(x, xd)
        self._check_platform(legs, xf, batch)
        J = np.linalg.inv(legs.G[:, :, 0, :])
        return (-J @ legs.G_dot[:, :, 0, :] @ J).reshape(*batch, 3, 3)

    def passive_angle_gradient(self, x: np.ndarray) -> np.ndarray:
        """Gradients ``d qp_i / d x`` of the passive joint angles, shape ``(..., 3, 3)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Row i is ``d qp_i / d[x, y, phi]``.
        """
        legs, _, _, batch = self._legs(x)
        return legs.G[:, :, 1, :].reshape(*batch, 3, 3)

    def clamping_angles(self, x: np.ndarray) -> np.ndarray:
        """Clamping angles ``q_cl,i = pi - qp_i`` (rad), shape ``(..., 3)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            The inner angle between the active and passive link of each chain.
        """
        return self.inverse_kinematics(x).q_cl

    def clamping_angle_gradient(self, x: np.ndarray) -> np.ndarray:
        """Gradients ``d q_cl,i / d x = -d qp_i / d x``, shape ``(..., 3, 3)``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Row i: how the clamping angle of chain i changes with the pose.
        """
        return -self.passive_angle_gradient(x)

    def singularity_measure(self, x: np.ndarray) -> SingularityMeasure:
        """Distance from leg (type I) and platform (type II) singularities.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        SingularityMeasure
            Both measures, shape ``(...)`` each.
        """
        legs, _, _, batch = self._legs(x)
        m = kinematics.singularity_measure(self.packed, legs)
        return SingularityMeasure(platform=m.platform.reshape(batch), legs=m.legs.reshape(batch))

    # --- dynamics ------------------------------------------------------------------------

    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """Operational-space mass matrix ``M_x``, symmetric positive definite.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., 3, 3)`` (kg, kg m, kg m^2).
        """
        legs, xf, _, batch = self._legs(x)
        return dynamics.mass_matrix(self.packed, xf, legs).reshape(*batch, 3, 3)

    def coriolis_matrix(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Coriolis matrix ``C_x`` (``c_x = C_x x'``, ``M_x' = C_x + C_x^T``).

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., 3, 3)``.
        """
        legs, xf, xdf, batch = self._legs(x, xd)
        return dynamics.coriolis_matrix(self.packed, xf, xdf, legs).reshape(*batch, 3, 3)

    def velocity_terms(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Centrifugal and Coriolis terms ``c_x = C_x x'`` (N, N, N m).

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., 3)``.
        """
        legs, xf, xdf, batch = self._legs(x, xd)
        C = dynamics.coriolis_matrix(self.packed, xf, xdf, legs)
        return np.einsum("nij,nj->ni", C, xdf).reshape(*batch, 3)

    def friction_force(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Joint friction in platform coordinates, ``F_fr,x = J_q,x^T tau_fr``.

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            Shape ``(..., 3)`` (N, N, N m).
        """
        legs, _, _, batch = self._legs(x)
        xdf = self._vector(xd, len(legs.G), "xd")
        return dynamics.friction_force(self.packed, xdf, legs).reshape(*batch, 3)

    def inverse_dynamics(
        self,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        F_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        """Platform force of the motors, ``F_m = M_x x'' + c_x + F_fr,x - F_ext``.

        Parameters
        ----------
        x, xd, xdd : array_like
            Platform poses, twists and accelerations, shape ``(..., 3)``.
        F_ext : array_like, optional
            External wrench on the platform coordinates (N, N, N m); default zero.

        Returns
        -------
        numpy.ndarray
            ``F_m``, shape ``(..., 3)``.
        """
        legs, xf, xdf, batch = self._legs(x, xd)
        n = len(xf)
        P = self.packed
        M = dynamics.mass_matrix(P, xf, legs)
        C = dynamics.coriolis_matrix(P, xf, xdf, legs)
        F = (
            np.einsum("nij,nj->ni", M, self._vector(xdd, n, "xdd"))
            + np.einsum("nij,nj->ni", C, xdf)
            + dynamics.friction_force(P, xdf, legs)
            - self._vector(F_ext, n, "F_ext")
        )
        return F.reshape(*batch, 3)

    def actuator_torques(self, x: np.ndarray, F_m: np.ndarray) -> np.ndarray:
        """Motor torques from the platform force, ``tau_a = J_x,qa^T F_m``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.
        F_m : array_like
            Platform force of the motors, shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            ``tau_a`` (N m), shape ``(..., 3)``.

        Raises
        ------
        SingularPoseError
            At or near a platform singularity, where no torque produces some forces.
        """
        legs, xf, _, batch = self._legs(x)
        self._check_platform(legs, xf, batch)
        F = self._vector(F_m, len(xf), "F_m")
        tau = np.linalg.solve(np.swapaxes(legs.G[:, :, 0, :], -1, -2), F[..., None])[..., 0]
        return tau.reshape(*batch, 3)

    def platform_forces(self, x: np.ndarray, tau_a: np.ndarray) -> np.ndarray:
        """Platform force of given motor torques, ``F_m = J_qa,x^T tau_a``.

        Parameters
        ----------
        x : array_like
            Platform poses, shape ``(..., 3)``.
        tau_a : array_like
            Motor torques (N m), shape ``(..., 3)``.

        Returns
        -------
        numpy.ndarray
            ``F_m``, shape ``(..., 3)``.
        """
        legs, xf, _, batch = self._legs(x)
        tau = self._vector(tau_a, len(xf), "tau_a")
        return np.einsum("nji,nj->ni", legs.G[:, :, 0, :], tau).reshape(*batch, 3)

    def forward_dynamics(
        self,
        x: np.ndarray,
        xd: np.ndarray,
        tau_a: np.ndarray,
        F_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        """Platform acceleration ``x'' = M_x^-1 (F_m + F_ext - c_x - F_fr,x)``.

        Parameters
        ----------
        x, xd : array_like
            Platform poses and twists, shape ``(..., 3)``.
        tau_a : array_like
            Motor torques (N m), shape ``(..., 3)``.
        F_ext : array_like, optional
            External wrench in platform coordinates; default zero.

        Returns
        -------
        numpy.ndarray
            ``x''``, shape ``(..., 3)``.
        """
        legs, xf, xdf, batch = self._legs(x, xd)
        n = len(xf)
        P = self.packed
        M = dynamics.mass_matrix(P, xf, legs)
        C = dynamics.coriolis_matrix(P, xf, xdf, legs)
        F_m = np.einsum("nji,nj->ni", legs.G[:, :, 0, :], self._vector(tau_a, n, "tau_a"))
        rhs = (
            F_m
            + self._vector(F_ext, n, "F_ext")
            - np.einsum("nij,nj->ni", C, xdf)
            - dynamics.friction_force(P, xdf, legs)
        )
        return np.linalg.solve(M, rhs[..., None])[..., 0].reshape(*batch, 3)

    def realtime(self):
        """The lean single-pose evaluator of the same model, for the 1 kHz loop.

        Returns
        -------
        prcontact.robot.realtime.RealtimeModel
            Compiled kernels with preallocated buffers.
        """
        from prcontact.robot.realtime import RealtimeModel

        return RealtimeModel(
            self.params,
            fk_max_iterations=self.fk_max_iterations,
            fk_tolerance=self.fk_tolerance,
            singular_tolerance=self.singular_tolerance,
        )
