"""The wetted hull of the whole bridge as one mesh with piecewise-rigid modes.

Why one mesh and not one body per pontoon: the pontoons touch, so N boxes would share
N - 1 coincident internal faces (two panels on top of each other with opposite
normals, a singular BEM system), and removing them by hand leaves open boxes that
Capytaine's multibody join does not treat differently from one hull anyway. The wetted
surface of the bridge at rest is one box ``N l x B x T`` (bottom, two long sides, two
ends); the motion of pontoon k is a *generalised* mode that moves only the panels of
pontoon k: heave_k (a vertical translation) and pitch_k (a rotation about the
transverse axis through ``(x_c, 0, 0)``). Panel edges are placed on every pontoon
boundary so that no panel straddles two pontoons.

The hull is symmetric about ``y = 0`` (xOz) and, centred on ``x = 0``, about the
bridge's mid-length (yOz): only a quarter is stored (nested
``ReflectionSymmetricMesh``), so Capytaine solves four blocks of a quarter of the
size. The modes themselves need not be symmetric (pitch_0 is not): Capytaine's
block-circulant solve takes any right-hand side (checked in the tests against the
plain, non-symmetric mesh).

Frames: Capytaine's x is the bridge's abscissa minus half its length (m); the
database stores the pontoon centres in the twin's frame, ``x_c = (k + 1/2) l``.
Pitch sign: Capytaine's rotation about +y moves a point at x vertically by
``-a (x - x_c)``, the twin's convention (docs/physics.md section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.errors import ConfigError

__all__ = ['HullSpec', 'x_nodes_half', 'quarter_mesh_arrays', 'build_body', 'dof_names']


@dataclass(frozen=True)
class HullSpec:
    """Geometry of the wetted bridge hull (m) and the target panel edge (m)."""

    n_pontoons: int
    pontoon_length_m: float
    pontoon_width_m: float
    draft_m: float
    panel_size_m: float

    def __post_init__(self):
        if not (isinstance(self.n_pontoons, (int, np.integer)) and self.n_pontoons >= 1):
            raise ConfigError(f'n_pontoons = {self.n_pontoons!r}: expected an integer >= 1')
        for name in ('pontoon_length_m', 'pontoon_width_m', 'draft_m', 'panel_size_m'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f'{name} = {v!r} m: expected a finite length > 0')

    @property
    def bridge_length_m(self) -> float:
        return self.n_pontoons * self.pontoon_length_m

    @property
    def x_centres_bem(self) -> np.ndarray:
        """Pontoon centres in Capytaine's frame (N,) m (bridge centred on x = 0)."""
        return (np.arange(self.n_pontoons) + 0.5) * self.pontoon_length_m - 0.5 * self.bridge_length_m

    @property
    def x_centres_twin(self) -> np.ndarray:
        """Pontoon centres in the twin's frame, ``(k + 1/2) l`` (N,) m."""
        return (np.arange(self.n_pontoons) + 0.5) * self.pontoon_length_m


def _n_div(length: float, size: float) -> int:
    return max(1, math.ceil(length / size - 1e-9))


def x_nodes_half(spec: HullSpec) -> np.ndarray:
    """Panel edges along x on the half ``x <= 0`` (M+1,) m, with every pontoon boundary."""
    l, half = spec.pontoon_length_m, 0.5 * spec.bridge_length_m
    per = _n_div(l, spec.panel_size_m)
    nodes = []
    for k in range(spec.n_pontoons):
        a, b = k * l - half, (k + 1) * l - half
        if a >= -1e-12:
            break
        if b > 1e-12:                               # the centre pontoon (N odd): cut at x = 0
            nodes.append(np.linspace(a, 0.0, _n_div(-a, spec.panel_size_m) + 1))
        else:
            nodes.append(np.linspace(a, min(b, 0.0), per + 1))
    x = np.unique(np.concatenate(nodes).round(12))
    x[-1] = 0.0
    return x


def _grid(u: np.ndarray, v: np.ndarray, place) -> tuple[np.ndarray, np.ndarray]:
    """Quads over the tensor grid u x v; ``place(U, V) -> (n, 3)`` points."""
    uu, vv = np.meshgrid(u, v, indexing='ij')
    pts = place(uu.ravel(), vv.ravel())
    nv = len(v)
    i, j = np.meshgrid(np.arange(len(u) - 1), np.arange(nv - 1), indexing='ij')
    i, j = i.ravel(), j.ravel()
    quads = np.stack([i * nv + j, (i + 1) * nv + j, (i + 1) * nv + j + 1, i * nv + j + 1], axis=1)
    return pts, quads


def quarter_mesh_arrays(spec: HullSpec, *, lid: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) m and quads (F, 4) of the quarter ``x <= 0, y <= 0`` of the hull.

    The quarter holds the bottom ``z = -T``, the long side ``y = -B/2`` and the end
    ``x = -N l / 2`` (or, with ``lid=True``, only the interior lid ``z = 0`` over the
    same x/y grid). Normals point out of the hull, into the water (checked by the
    caller against Capytaine's ``faces_normals``).
    """
    x = x_nodes_half(spec)
    hb, t = 0.5 * spec.pontoon_width_m, spec.draft_m
    y = np.linspace(-hb, 0.0, _n_div(hb, spec.panel_size_m) + 1)
    z = np.linspace(-t, 0.0, _n_div(t, spec.panel_size_m) + 1)
    parts = []
    if lid:
        parts.append(_grid(x, y, lambda u, v: np.stack([u, v, np.zeros_like(u)], 1)))
    else:
        # bottom: x then y gives a normal along -z with the (i,j),(i+1,j),(i+1,j+1) order
        parts.append(_grid(y, x, lambda u, v: np.stack([v, u, np.full_like(u, -t)], 1)))
        parts.append(_grid(x, z, lambda u, v: np.stack([u, np.full_like(u, -hb), v], 1)))
        parts.append(_grid(y, z, lambda u, v: np.stack([np.full_like(u, x[0]), u, v], 1)[:, [0, 1, 2]]))
    verts, quads, off = [], [], 0
    for p, q in parts:
        verts.append(p)
        quads.append(q + off)
        off += len(p)
    return np.concatenate(verts), np.concatenate(quads)


def dof_names(n_pontoons: int) -> list[str]:
    """The contract's DOF order: heave_0, pitch_0, heave_1, pitch_1, ..."""
    return [f'{kind}_{k}' for k in range(n_pontoons) for kind in ('heave', 'pitch')]


def _symmetric(cpt, verts, quads, name):
    quarter = cpt.Mesh(verts, quads, name=f'quarter_{name}')
    # orient every panel outwards: the quarter's outward directions are -x, -y, -z
    n = quarter.faces_normals
    flip = (n @ np.array([1.0, 1.0, 1.0])) > 0
    if flip.any():
        quads = quads.copy()
        quads[flip] = quads[flip][:, ::-1]
        quarter = cpt.Mesh(verts, quads, name=f'quarter_{name}')
    half = cpt.ReflectionSymmetricMesh(quarter, plane='yOz', name=f'half_{name}')
    return cpt.ReflectionSymmetricMesh(half, plane='xOz', name=name)


#: Capytaine's panel quadrature for the hull (2 x 2 Gauss points per quad). With the
#: default one-point rule the wave part of the Green function between the bottom
#: panels, 2 T = 0.2 m from their free-surface images and 0.7 m wide, is integrated so
#: badly that the 15-pontoon solution blows up above 3.5 rad/s (B x 10, A < 0; see
#: docs/hydro_database.md); with this rule it is smooth and converges.
QUADRATURE = 'Gauss-Legendre 2'


def build_body(spec: HullSpec, *, lid: bool = False, symmetric: bool = True,
               quadrature: str | None = QUADRATURE):
    """The Capytaine ``FloatingBody`` of the hull with the 2N generalised modes.

    No lid by default: the irregular frequencies of a box of draft T all lie above
    ``sqrt(g/T)`` (10 rad/s at T = 0.098 m; Capytaine's own estimate agrees), beyond the
    database's range; ``lid=True`` adds the interior lid at z = 0 (it degrades the
    solution at this draft, the lid being 0.1 m from the bottom panels).
    ``symmetric=False`` builds the same panels as one plain mesh (for the check of the
    symmetric solve). ``quadrature``: see :data:`QUADRATURE` (None: one point).
    """
    import capytaine as cpt
    from capytaine.bodies.dofs import DofOnSubmesh, RotationDof, TranslationDof

    verts, quads = quarter_mesh_arrays(spec)
    mesh = _symmetric(cpt, verts, quads, 'bridge_hull')
    lid_mesh = None
    if lid:
        lv, lq = quarter_mesh_arrays(spec, lid=True)
        lid_mesh = _symmetric(cpt, lv, lq, 'bridge_lid')
    if not symmetric:
        mesh = mesh.merged()
        lid_mesh = lid_mesh.merged() if lid_mesh is not None else None
    if quadrature is not None:
        mesh = mesh.with_quadrature(quadrature)
    centres = mesh.faces_centers
    k_of_face = np.floor((centres[:, 0] + 0.5 * spec.bridge_length_m) / spec.pontoon_length_m)
    k_of_face = np.clip(k_of_face.astype(int), 0, spec.n_pontoons - 1)
    dofs = {}
    for k, xc in enumerate(spec.x_centres_bem):
        mask = k_of_face == k
        dofs[f'heave_{k}'] = DofOnSubmesh(TranslationDof(direction=(0.0, 0.0, 1.0)), mask)
        dofs[f'pitch_{k}'] = DofOnSubmesh(
            RotationDof(rotation_center=(float(xc), 0.0, 0.0), direction=(0.0, 1.0, 0.0)), mask)
    return cpt.FloatingBody(mesh=mesh, dofs=dofs, lid_mesh=lid_mesh, name='bridge_hull')
