"""``torus-mesh frequencies``: base frequencies and rotation number of a torus sampled along a
trajectory (a mesh made with ``--time-column``)."""
from __future__ import annotations

import json

from ..errors import InputError

FREQ_HELP = "base frequencies, rotation number and their uncertainty of a mesh with a time column"


def mesh_frequencies(mesh):
    """The :class:`~torus_core.frequencies.FrequencyFit` of ``mesh`` (stored, or fitted now)."""
    from ..mesh_model import fit_models

    if "phase" not in mesh.models:
        if mesh.time_column is None:
            raise InputError("the mesh has no time column: mesh the trajectory with "
                             "--time-column NAME (e.g. t) to get its frequencies")
        fit_models(mesh)
    return mesh.models["phase"].frequencies


def cmd_frequencies(args):
    from ..io import read_mesh

    f = mesh_frequencies(read_mesh(args.mesh))
    if args.json:
        print(json.dumps(f.as_dict(), indent=2, default=float))
        return 0
    q = f.basis.tolist()
    print(f"omega_1 = {f.omega[0]:.15g} +- {f.omega_sigma[0]:.2g} rad/time "
          f"(period T = 2 pi / omega_1 = {f.period:.15g})")
    print(f"omega_2 = {f.omega[1]:.15g} +- {f.omega_sigma[1]:.2g} rad/time")
    print(f"rotation number = {f.rotation_number:.15g} +- {f.rotation_number_sigma:.2g} turns "
          f"per period ({f.rotation_number * 6.283185307179586:.15g} rad)")
    print(f"frequency basis: theta / 2 pi = {q} (u, v) + periodic  (unimodular)")
    print(f"time span: {f.diagnostics.get('time_span_periods', float('nan')):.1f} periods")
    return 0


def register(sub):
    p = sub.add_parser("frequencies", help=FREQ_HELP, description=FREQ_HELP + ". omega in rad "
                       "per unit of the time column; the rotation number in [0, 1/2] turns.")
    p.add_argument("mesh", help="mesh file (.npz or .ply) made with 'mesh --time-column'")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_frequencies)
