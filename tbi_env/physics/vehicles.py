"""Vehicle models: mass, damping and stiffness matrices of the train.

Conventions: vertical displacements positive upwards, pitch positive nose-up (a point a distance
``s`` ahead of a body centre moves ``y + s·θ``). Gravity acts downwards. The wheelset DOFs of a
train are collected by :class:`TrainMatrices` (``wheel_dof``), in train order (front wheelset
first), matching the wheelset order of :attr:`~tbi_env.physics.config.ModelConfig.wheel_offsets`.

Library (presets in ``tbi_env/presets/vehicle-*.toml``): ``sks`` (default, physics.md §1.1),
``ice3`` (§1.2), ``sprung-mass`` and ``moving-force`` (validation vehicles, §6.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbi_env.physics.config import (
    GRAVITY,
    MovingForceVehicle,
    SprungMassVehicle,
    TenDofVehicle,
    TrainConfig,
    Vehicle,
)

TEN_DOF_NAMES = (
    "body_bounce",
    "body_pitch",
    "bogie1_bounce",
    "bogie1_pitch",
    "bogie2_bounce",
    "bogie2_pitch",
    "wheel1",
    "wheel2",
    "wheel3",
    "wheel4",
)


@dataclass(frozen=True, kw_only=True)
class VehicleMatrices:
    """Matrices of one vehicle.

    Attributes
    ----------
    M, C, K : (n, n) mass [kg, kg·m²], damping [N·s/m], stiffness [N/m] matrices.
    gravity : (n,) gravity load [N] (negative = downwards).
    wheel_dof : (n_wheelsets,) index of each wheelset DOF (empty for a moving force).
    body_dof : index of the DOF whose acceleration is reported as car-body acceleration (-1: none).
    static_wheel_loads : (n_wheelsets,) static contact force of each wheelset [N].
    prescribed_force : (n_wheelsets,) for a moving force the constant downward force [N], else empty.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    gravity: np.ndarray
    wheel_dof: np.ndarray
    body_dof: int
    static_wheel_loads: np.ndarray
    prescribed_force: np.ndarray


def _spring(n: int, i: int, coef_i: float, j: int, coef_j: float, k: float, K: np.ndarray) -> None:
    """Add k·bbᵀ with b = coef_j e_j − coef_i e_i (a spring between two DOF combinations)."""
    b = np.zeros(n)
    b[i] -= coef_i
    b[j] += coef_j
    K += k * np.outer(b, b)


def ten_dof_matrices(v: TenDofVehicle, gravity: float = GRAVITY) -> VehicleMatrices:
    """10-DOF car: [y_c, θ_c, y_t1, θ_t1, y_t2, θ_t2, y_w1..y_w4] (front bogie/wheel first)."""
    n = 10
    M = np.diag(
        [
            v.body_mass,
            v.body_pitch_inertia,
            v.bogie_mass,
            v.bogie_pitch_inertia,
            v.bogie_mass,
            v.bogie_pitch_inertia,
            v.wheelset_mass,
            v.wheelset_mass,
            v.wheelset_mass,
            v.wheelset_mass,
        ]
    )
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    Lc, Lt = v.bogie_half_spacing, v.wheelbase_half
    for bogie, s in ((0, +Lc), (1, -Lc)):
        yt, tt = 2 + 2 * bogie, 3 + 2 * bogie
        # secondary: bogie centre minus body point at s
        b = np.zeros(n)
        b[yt] = 1.0
        b[0] = -1.0
        b[1] = -s
        K += v.secondary_stiffness * np.outer(b, b)
        C += v.secondary_damping * np.outer(b, b)
        for w, st in ((0, +Lt), (1, -Lt)):
            yw = 6 + 2 * bogie + w
            b = np.zeros(n)
            b[yw] = 1.0
            b[yt] = -1.0
            b[tt] = -st
            K += v.primary_stiffness * np.outer(b, b)
            C += v.primary_damping * np.outer(b, b)
    grav = -gravity * np.diag(M).copy()
    grav[[1, 3, 5]] = 0.0
    p0 = (v.body_mass / 4 + v.bogie_mass / 2 + v.wheelset_mass) * gravity
    return VehicleMatrices(
        M=M,
        C=C,
        K=K,
        gravity=grav,
        wheel_dof=np.arange(6, 10),
        body_dof=0,
        static_wheel_loads=np.full(4, p0),
        prescribed_force=np.zeros(0),
    )


def sprung_mass_matrices(v: SprungMassVehicle, gravity: float = GRAVITY) -> VehicleMatrices:
    """Sprung mass over a wheel: [y_sprung, y_wheel]."""
    M = np.diag([v.mass, v.wheel_mass])
    b = np.array([-1.0, 1.0])
    K = v.stiffness * np.outer(b, b)
    C = v.damping * np.outer(b, b)
    grav = -gravity * np.array([v.mass, v.wheel_mass])
    return VehicleMatrices(
        M=M,
        C=C,
        K=K,
        gravity=grav,
        wheel_dof=np.array([1]),
        body_dof=0,
        static_wheel_loads=np.array([(v.mass + v.wheel_mass) * gravity]),
        prescribed_force=np.zeros(0),
    )


def moving_force_matrices(v: MovingForceVehicle) -> VehicleMatrices:
    z = np.zeros((0, 0))
    return VehicleMatrices(
        M=z,
        C=z,
        K=z,
        gravity=np.zeros(0),
        wheel_dof=np.zeros(0, dtype=int),
        body_dof=-1,
        static_wheel_loads=np.array([float(v.force)]),
        prescribed_force=np.array([float(v.force)]),
    )


def vehicle_matrices(v: Vehicle, gravity: float = GRAVITY) -> VehicleMatrices:
    """Matrices of one vehicle of any kind."""
    if isinstance(v, TenDofVehicle):
        return ten_dof_matrices(v, gravity)
    if isinstance(v, SprungMassVehicle):
        return sprung_mass_matrices(v, gravity)
    if isinstance(v, MovingForceVehicle):
        return moving_force_matrices(v)
    raise TypeError(f"vehicle = {v!r} is not a vehicle dataclass")


def uncoupled_frequencies_hz(v: TenDofVehicle) -> dict[str, float]:
    """Uncoupled frequencies √(K_dd/M_dd)/2π of body/bogie bounce and pitch [Hz] (others held fixed)."""
    m = ten_dof_matrices(v)
    f = np.sqrt(np.diag(m.K)[:6] / np.diag(m.M)[:6]) / (2 * np.pi)
    return {
        "body_bounce": float(f[0]),
        "body_pitch": float(f[1]),
        "bogie_bounce": float(f[2]),
        "bogie_pitch": float(f[3]),
    }


@dataclass(frozen=True, kw_only=True)
class TrainMatrices:
    """Block-diagonal matrices of the whole train (vehicles coupled only through the rail).

    Attributes
    ----------
    M, C, K : (n_v, n_v) train matrices; gravity : (n_v,) [N].
    wheel_dof : (n_contact,) train DOF of each *contact* wheelset (moving forces excluded).
    contact_index : (n_w,) for each wheelset its row in ``wheel_dof`` or -1 (prescribed force).
    prescribed_force : (n_w,) downward force of each prescribed-force wheelset [N] (0 elsewhere).
    body_dof : (n_vehicles,) train DOF of each car body (-1: none).
    static_wheel_loads : (n_w,) [N].
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    gravity: np.ndarray
    wheel_dof: np.ndarray
    contact_index: np.ndarray
    prescribed_force: np.ndarray
    body_dof: np.ndarray
    static_wheel_loads: np.ndarray

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]


def train_matrices(train: TrainConfig, gravity: float = GRAVITY) -> TrainMatrices:
    """Assemble the train of ``train.n_vehicles`` identical vehicles."""
    vm = vehicle_matrices(train.vehicle, gravity)
    nv1 = vm.M.shape[0]
    N = train.n_vehicles
    n = nv1 * N
    M = np.zeros((n, n))
    C = np.zeros((n, n))
    K = np.zeros((n, n))
    grav = np.zeros(n)
    wheel_dof, contact_index, pres, body, loads = [], [], [], [], []
    nw1 = train.vehicle.n_wheelsets
    for i in range(N):
        o = i * nv1
        M[o : o + nv1, o : o + nv1] = vm.M
        C[o : o + nv1, o : o + nv1] = vm.C
        K[o : o + nv1, o : o + nv1] = vm.K
        grav[o : o + nv1] = vm.gravity
        body.append(o + vm.body_dof if vm.body_dof >= 0 else -1)
        for w in range(nw1):
            loads.append(vm.static_wheel_loads[w])
            if vm.prescribed_force.size:
                contact_index.append(-1)
                pres.append(vm.prescribed_force[w])
            else:
                contact_index.append(len(wheel_dof))
                wheel_dof.append(o + vm.wheel_dof[w])
                pres.append(0.0)
    return TrainMatrices(
        M=M,
        C=C,
        K=K,
        gravity=grav,
        wheel_dof=np.array(wheel_dof, dtype=np.int64),
        contact_index=np.array(contact_index, dtype=np.int64),
        prescribed_force=np.array(pres, dtype=float),
        body_dof=np.array(body, dtype=np.int64),
        static_wheel_loads=np.array(loads, dtype=float),
    )
