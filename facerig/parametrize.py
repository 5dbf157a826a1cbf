"""Curvenet parametrization: spreading curvenet weights over the whole surface.

``min_x xᵀLx + κ‖Bx − Sw‖²`` for every weight map w, all maps in one solve
with one factorization (Talbot, Sheffler, de Goes 2026).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .binding import Binding
from .curvenet import Curvenet
from .errors import CurvenetError
from .mesh import PolyMesh


@dataclass
class Parametrization(Mapping):
    """Weight maps on every mesh point, keyed by map name.

    Attributes
    ----------
    maps : dict of str → (N,) array
    unreached : list of int
        Mesh components no curvenet sample reaches (they hold ``fill``).
    residuals : dict of str → (M,) array
        ``|Bx − Sw|`` at each sample, per map.
    binding : Binding
        The binding (and factorization) used; pass it back to re-solve.
    """

    maps: dict
    unreached: list
    residuals: dict
    binding: Binding = field(repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.maps[name]
        except KeyError:
            raise CurvenetError(f"no weight map named '{name}'; maps: {', '.join(self.maps)}") from None

    def __iter__(self):
        return iter(self.maps)

    def __len__(self) -> int:
        return len(self.maps)


def parametrize(mesh: PolyMesh, curvenet: Curvenet, kappa: float | None = None,
                density: float = 5.0, fill: float = 0.0, maps=None,
                binding: Binding | None = None) -> Parametrization:
    """Solve the weight maps of a curvenet over its mesh.

    Parameters
    ----------
    mesh : PolyMesh
        The rest mesh.
    curvenet : Curvenet
        A net on ``mesh`` with weight maps.
    kappa : float, optional
        Sample stiffness; ``100 × mean edge length`` by default.
    density : float
        Rasterization density.
    fill : float
        Value given to mesh components that no sample reaches.
    maps : list of str, optional
        Which maps to solve (all by default).
    binding : Binding, optional
        A binding from an earlier call on the same net; reused as is (no
        refactorization) after weight edits, and after structural edits
        (points, curves) with a numeric refactorization only.

    Returns
    -------
    Parametrization

    Examples
    --------
    >>> from facerig.mesh import PolyMesh
    >>> m = PolyMesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [4], [0, 1, 2, 3])
    >>> net = Curvenet(m); a, b = net.add_point(vertex=0), net.add_point(vertex=2)
    >>> _ = net.add_curve([a, b]); net.set_weight("u", a, 0.0); net.set_weight("u", b, 1.0)
    >>> p = parametrize(m, net)
    >>> p["u"].round(2).tolist()
    [0.0, 0.5, 1.0, 0.5]
    """
    if binding is None:
        binding = Binding(mesh, curvenet, kappa=kappa, density=density)
    elif not binding.matches(curvenet):
        raise CurvenetError("the binding was built for another curvenet; build a new binding")
    names = curvenet.map_names if maps is None else list(maps)
    W = curvenet.weight_matrix(names)
    Sw = binding.S @ W
    X = binding.solve(Sw, fill=fill)
    res = np.abs(binding.B @ X - Sw)
    return Parametrization(
        maps={n: X[:, k] for k, n in enumerate(names)},
        unreached=list(binding.unreached),
        residuals={n: res[:, k] for k, n in enumerate(names)},
        binding=binding)
