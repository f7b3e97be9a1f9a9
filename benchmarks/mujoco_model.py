"""The bridge model of floating_bridge_twin in MuJoCo (benchmark only).

Same chain and coordinates: pontoon 1 has a slide joint along z (z1) and a hinge
about y at its left end (th1); pontoon k is a child of k-1 at (l, 0, 0) with a hinge
about y (a_k), so ``qpos = q = (z1, th1, a2..aN)`` exactly (MuJoCo's positive
rotation about +y tilts the +x end down, as Ry of docs/physics.md). Angles are in
radians (``compiler.degree = False``; MuJoCo's builder defaults to degrees). Hinge stops are
joint limits ``range = [-alpha0, alpha0]`` (MuJoCo's soft constraint, not the twin's
plastic Moreau-Jean stop). No geoms: nothing collides.

Inertia: the body has mass ``m + dm`` at the centroid and pitch inertia ``I + dI``:
the added pitch inertia is exact, the added heave mass is made isotropic (it also
acts on the centroid's small horizontal acceleration, which the twin leaves out),
and the extra weight ``dm g`` is cancelled by an upward applied force.
Buoyancy (exact piecewise keel integral, as hydro.py), heave and pitch damping and
the vehicle as a moving force are computed from Python each step, vectorised over
pontoons, and applied through ``xfrc_applied`` (world force and torque at each
body's centre of mass).
"""

from __future__ import annotations

import mujoco
import numpy as np

from floating_bridge_twin.core.homogeneous import GRAVITY
from floating_bridge_twin.core.state import equilibrium_node_height

_G = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])


def build(model, *, dense: bool = True) -> mujoco.MjModel:
    """The compiled MuJoCo model (built with MjSpec: MJCF text cannot nest 1000 bodies),
    semi-implicit Euler at the model's dt, radians, contacts off."""
    spec = mujoco.MjSpec()
    spec.compiler.degree = False                 # angles in radians (MJCF default: degrees)
    spec.option.timestep = model.dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.jacobian = (mujoco.mjtJacobian.mjJAC_DENSE if dense
                            else mujoco.mjtJacobian.mjJAC_SPARSE)
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    l = model.pontoon_length
    cx, _, cz = model.centroid_in_pontoon
    mass = model.pontoon_mass + model.added_mass
    iy = model.pitch_inertia + model.added_pitch_inertia
    # principal moments of the twin's box (model.J_kk): Jxx + Jzz = I + dI (pitch)
    l2, D2 = l * l, model.pontoon_depth ** 2
    jxx, jzz = iy * l2 / (l2 + D2), iy * D2 / (l2 + D2)
    jyy = mass * model.pontoon_width ** 2 / 12.0
    a0 = model.hinge_play
    parent = spec.worldbody
    for k in range(model.pontoons):
        b = parent.add_body(name=f'p{k}', pos=[0.0 if k == 0 else l, 0.0, 0.0])
        b.explicitinertial = True
        b.mass = mass
        b.ipos = [cx, 0.0, cz]
        b.inertia = [jyy + jzz, jxx + jzz, jxx + jyy]
        if k == 0:
            b.add_joint(name='z1', type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
            b.add_joint(name='th1', type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        else:
            j = b.add_joint(name=f'a{k + 1}', type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
            if a0 is not None:
                j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                j.range = [-a0, a0]
        parent = b
    return spec.compile()


class MujocoBridge:
    """A MuJoCo bridge plus the twin's hydrodynamic and vehicle loads from Python."""

    def __init__(self, model, *, dense: bool = True):
        self.model = model
        self.m = build(model, dense=dense)
        self.d = mujoco.MjData(self.m)
        self.d.qpos[0] = equilibrium_node_height(model)
        mujoco.mj_forward(self.m, self.d)
        self.N = model.pontoons
        self.vehicle_x = 0.0
        self.vehicle_speed = 0.0
        self.vehicle_mass = 0.0

    def loads(self) -> None:
        """Write buoyancy, damping, vehicle and the added-mass weight correction into
        ``xfrc_applied`` (N, N m) from the current qpos, qvel (vectorised, O(N))."""
        mo = self.model
        q, dq = self.d.qpos, self.d.qvel
        N, l, h, D = self.N, mo.pontoon_length, mo.hinge_height, mo.pontoon_depth
        th = np.cumsum(q[1:])
        om = np.cumsum(dq[1:])
        c, s = np.cos(th), np.sin(th)
        nx = np.concatenate(([0.0], np.cumsum(l * c)))
        nz = np.concatenate(([0.0], np.cumsum(-l * s))) + q[0]
        # buoyancy: -z_keel(s) = e0 + e1 s on [0, l], clamped to [0, D] (nonlinear)
        e0 = -nz[:-1] + h * c
        e1 = s
        if mo.buoyancy == 'nonlinear':
            with np.errstate(divide='ignore', invalid='ignore'):
                b1 = np.where(e1 != 0.0, -e0 / e1, -1.0)
                b2 = np.where(e1 != 0.0, (D - e0) / e1, -1.0)
            b = np.clip(np.sort(np.stack([b1, b2], 1), 1), 0.0, l)
            ends = np.concatenate([np.zeros((N, 1)), b, np.full((N, 1), l)], 1)
        else:
            ends = np.stack([np.zeros(N), np.full(N, l)], 1)
        a = ends[:, :-1]
        w = ends[:, 1:] - a
        sq = (a[:, :, None] + w[:, :, None] * _G).reshape(N, -1)
        wq = np.repeat(0.5 * w, 2, axis=1)
        d = e0[:, None] + e1[:, None] * sq
        if mo.buoyancy == 'nonlinear':
            d = np.clip(d, 0.0, D)
        fz = mo.water_density * GRAVITY * mo.pontoon_width * d * wq
        xk = nx[:-1, None] + c[:, None] * sq - s[:, None] * h
        cx, _, cz = mo.centroid_in_pontoon
        rx = c * cx + s * cz
        xc = nx[:-1] + rx
        F = fz.sum(1)
        T = -np.sum((xk - xc[:, None]) * fz, axis=1)
        # heave damping on the centroid's vertical speed, pitch damping, dm g upward
        vnz = np.concatenate(([dq[0]], dq[0] - np.cumsum(om * l * c)))
        vcz = vnz[:-1] - om * rx
        F = F - mo.heave_damping * vcz + mo.added_mass * GRAVITY
        T = T - mo.pitch_damping * om
        # the vehicle as a moving force at its deck point
        xv = self.vehicle_x
        if self.vehicle_mass > 0.0 and 0.0 <= xv <= N * l:
            k = min(int(xv // l), N - 1)
            sv = xv - k * l
            e = mo.deck_z_in_pontoon
            x = nx[k] + c[k] * sv + s[k] * e
            f = -self.vehicle_mass * GRAVITY
            F[k] += f
            T[k] += -(x - xc[k]) * f
        xf = self.d.xfrc_applied
        xf[1:, 2] = F
        xf[1:, 4] = T

    def step(self, dt: float) -> None:
        """Loads from Python, one mj_step, vehicle advanced kinematically."""
        self.loads()
        mujoco.mj_step(self.m, self.d)
        self.vehicle_x += self.vehicle_speed * dt
