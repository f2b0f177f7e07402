"""``torus-mesh generate DATASET ...``: write built-in point clouds as CSV or NPZ.

Datasets: ``synthetic`` (tori with known angles), ``standard-map`` (4D coupled standard map),
``cr3bp`` (6D quasi-periodic tori of the CR3BP), ``default`` (the demo's Saturn-Enceladus
torus), ``orbit`` (a periodic orbit and its monodromy eigenvalues), ``libration`` (L1-L5).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import InputError
from . import deferred_help

def _systems_table() -> str:
    from ..datasets.cr3bp import SYSTEMS

    rows = ["  name               mu = m2/(m1+m2)        length unit      time unit"]
    for name, s in SYSTEMS.items():
        rows.append(f"  {name:<18} {s.mu:<22.15g} {s.length_km:>11.1f} km  "
                    f"{s.time_s:>10.1f} s ({s.time_s / 86400:.4f} d)")
    return "\n".join(rows)


GENERATE_EPILOG = """\
datasets (each has its own --help):
  synthetic      tori with known angles: --shape standard (R^3, x y z), clifford (R^4),
                 flat (R^D, D even >= 4; D = 6 gives x y z vx vy vz); --n points,
                 --sampling angle|area, --noise SIGMA (Gaussian, coordinate units),
                 --scale w1,...,wD (per-column factors), --R, --r (standard torus radii).
  standard-map   4D coupled standard map (Froeschle type; Lange et al., Chaos 24, 024409
                 (2014)), columns q1 q2 p1 p2 (dimensionless, mod 1): --K1 -2.25 --K2 -3.0
                 --xi 1.0, --amplitudes A1,A2 (normal-mode amplitudes about the elliptic-
                 elliptic fixed point at the origin, mod-1 units) or --initial q1,q2,p1,p2.
                 The orbit is classified (frequency drift, resonances, local dimension) and
                 rejected unless it is a regular 2-torus.
  cr3bp          6D quasi-periodic torus around a halo orbit (or a JPL catalogue orbit):
                 --system NAME|MU, --point 1|2, --branch N|S, --halo-z0 (nondimensional,
                 or e.g. 700km), --amplitude (torus circle RMS radius: nondimensional, e.g.
                 150km, or --amplitude-fraction of the orbit's RMS size), --hold jacobi|period,
                 --nodes N (invariant-circle nodes), --sampling trajectory|stroboscopic,
                 --thin auto|never|FACTOR, --units nondimensional|km, --catalogue FILE.JSON
                 with --row / --jacobi / --period (nondimensional) to start from a JPL orbit.
  default        the demo cloud: Saturn-Enceladus southern L2 halo torus, 6D, ~3000 points.
  orbit          a periodic orbit (halo or planar Lyapunov), sampled over one period, with
                 its period, Jacobi constant, closure error and monodromy eigenvalues.
  libration      positions and Jacobi constants of L1..L5 (printed as JSON).

CR3BP units: positions in units of the primaries' distance, times in units of 1/n (one
revolution = 2 pi), velocities in their ratio, rotating frame with the primaries at
(-mu, 0, 0) and (1 - mu, 0, 0); --units km gives km, km/s and s. Output CSV files have a
header row of column names (x, y, z, vx, vy, vz); --extra-columns appends jacobi and t.
A JSON file with the metadata is written next to the output (OUT.json). NPZ files hold
`points`, `columns`, `jacobi`, `time`, `angles` (when known) and `metadata` (JSON text).

preset systems (mu from JPL GM values, see torus_core/datasets/cr3bp.py):
{systems}

examples:
  torus-mesh generate default -o enceladus.csv
  torus-mesh generate cr3bp --system earth-moon --point 2 --branch S --halo-z0 0.067
      --amplitude-fraction 0.25 --sampling stroboscopic --n 2000 -o em_torus.npz
  torus-mesh generate standard-map --amplitudes 0.03,0.06 --n 2000 -o smap.csv
  torus-mesh generate synthetic --shape flat --dim 6 --n 800 -o flat6.csv
"""


def _floats(text, n=None, what="values"):
    try:
        vals = [float(t) for t in str(text).replace(";", ",").split(",") if t.strip()]
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise InputError(f"{what} needs {n} comma-separated numbers, got {text!r}")
    return vals


def _length(text, system, what):
    """A length given nondimensional ('0.003') or in km ('700km') -> nondimensional."""
    t = str(text).strip().lower()
    if t.endswith("km"):
        if system.length_km is None:
            raise InputError(f"{what} in km needs a preset system with a length unit")
        try:
            return float(t[:-2]) / system.length_km
        except ValueError:
            raise InputError(f"{what} must be a number, optionally with 'km', got {text!r}") from None
    try:
        return float(t)
    except ValueError:
        raise InputError(f"{what} must be a number, optionally with 'km', got {text!r}") from None


def _count(text):
    """argparse type of --n: a positive whole number."""
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of points, not {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"the number of points must be at least 1, not {n}")
    return n


def _non_negative(text):
    """argparse type of --noise: a number >= 0."""
    import argparse

    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
    if not x >= 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, not {text}")
    return x


def _with_outputs(run):
    """Run a generator with its outputs (OUT and OUT.json, and whatever else it writes) checked
    before the work and renamed into place together at the end (all or none)."""
    def checked(args):
        from ..io import OutputSet

        out = getattr(args, "output", None)
        paths = [out, out + ".json"] if out and run is not _run_libration else [out]
        with OutputSet(paths, inputs=[getattr(args, "catalogue", None)]):
            return run(args)

    return checked


def _write(args, points, columns, metadata, extras=None, angles=None):
    """Write points (+ extras) to args.output (.csv/.tsv/.npz) and OUT.json with metadata."""
    import numpy as np

    from ..io import json_default, write_bytes, write_points

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".tsv", ".txt", ".npz"):
        raise InputError(f"{out}: write .csv, .tsv or .npz, not {suffix or 'no suffix'!r}")
    extras = extras or {}
    meta_text = json.dumps(metadata, default=json_default, indent=1)
    if suffix == ".npz":
        arrays = {k: np.asarray(v) for k, v in extras.items()}
        if angles is not None:
            arrays["angles"] = np.asarray(angles)
        arrays["metadata"] = np.array(meta_text)
        write_points(out, points, columns, extra=arrays)
    else:
        pts, cols = np.asarray(points), list(columns)
        if getattr(args, "extra_columns", False) and extras:
            pts = np.column_stack([pts] + [np.asarray(v, dtype=np.float64) for v in extras.values()])
            cols += [{"time": "t"}.get(k, k) for k in extras]
        write_points(out, pts, cols)
    meta_path = out.with_name(out.name + ".json")
    write_bytes(meta_path, (meta_text + "\n").encode())
    return out, meta_path


def _summary(out, meta_path, n, columns, extra=""):
    print(f"wrote {out} ({n} points; columns {', '.join(columns)}) and {meta_path}{extra}",
          file=sys.stderr)


# --------------------------------------------------------------------------- datasets

def _run_synthetic(args):
    from ..datasets.synthetic import clifford_torus, flat_torus, standard_torus

    scale = _floats(args.scale, what="--scale") if args.scale else None
    if args.shape == "standard":
        pts, ang, cols = standard_torus(args.n, R=args.R, r=args.r, sampling=args.sampling,
                                        noise=args.noise, scale=scale, seed=args.seed)
    elif args.shape == "clifford":
        pts, ang, cols = clifford_torus(args.n, noise=args.noise, scale=scale, seed=args.seed)
    else:
        pts, ang, cols = flat_torus(args.n, dim=args.dim, scale=scale, noise=args.noise,
                                    seed=args.seed)
    meta = {"generator": f"torus_core.datasets.synthetic.{args.shape}_torus", "n": args.n,
            "noise": args.noise, "scale": scale, "seed": args.seed, "columns": cols,
            "angles": "ground-truth torus angles (rad) are stored in the NPZ array 'angles' "
                      "or, for CSV, in OUT.angles.csv"}
    extras = {}
    out, mp = _write(args, pts, cols, meta, extras, angles=ang)
    if out.suffix.lower() != ".npz":
        from ..io import write_points

        write_points(out.with_name(out.stem + ".angles.csv"), ang, ["theta0", "theta1"])
    _summary(out, mp, len(pts), cols)
    return 0


def _run_standard_map(args):
    from ..datasets.standard_map import standard_map_torus

    kw = dict(k1=args.K1, k2=args.K2, xi=args.xi, wrap=args.wrap, transient=args.transient,
              require_regular=not args.allow_irregular)
    if args.initial:
        pts, cols, info = standard_map_torus(args.n, _floats(args.initial, 4, "--initial"), **kw)
    else:
        pts, cols, info = standard_map_torus(args.n, amplitudes=_floats(args.amplitudes, 2,
                                                                        "--amplitudes"), **kw)
    out, mp = _write(args, pts, cols, info)
    _summary(out, mp, len(pts), cols, f"; {info['classification']['message']}")
    return 0


def _progress(args):
    if not getattr(args, "progress", False):
        return None

    def report(stage, fraction):
        # one write with its newline (a Ctrl-C between print's two writes glues lines)
        sys.stderr.write(f"torus-mesh generate: {stage} {100 * fraction:5.1f} %\n")

    return report


def _orbit_from_args(args):
    from ..datasets.cr3bp import get_system
    from ..datasets.jpl_catalogue import catalogue_orbit, read_jpl_catalogue
    from ..datasets.periodic import halo_orbit, libration_distance, lyapunov_orbit

    if args.catalogue:
        cat = read_jpl_catalogue(args.catalogue)
        orbit = catalogue_orbit(cat, args.row, jacobi_constant=args.jacobi, period=args.period)
        return orbit.system, orbit
    system = get_system(args.system)
    family = getattr(args, "family", "halo")
    if family == "lyapunov":
        ax = _length(args.ax, system, "--ax") if args.ax else None
        return system, lyapunov_orbit(system, args.point, ax)
    g = libration_distance(system.mu, args.point)
    z0 = abs(_length(args.halo_z0, system, "--halo-z0")) if args.halo_z0 else 0.75 * g
    return system, halo_orbit(system, args.point, z0, args.branch)


def _run_cr3bp(args):
    from ..datasets.periodic import monodromy
    from ..datasets.qp_torus import invariant_circle, orbit_size, sample_torus

    system, orbit = _orbit_from_args(args)
    monodromy(orbit)
    size = orbit_size(orbit)
    amp = _length(args.amplitude, system, "--amplitude") if args.amplitude else \
        args.amplitude_fraction * size
    circle = invariant_circle(orbit, amp, n_nodes=args.nodes, hold=args.hold,
                              progress=_progress(args))
    thin = {"auto": "auto", "never": False}.get(args.thin)
    if thin is None:
        try:
            thin = float(args.thin)
        except ValueError:
            raise InputError(f"--thin must be auto, never or a factor >= 1, not {args.thin!r}") \
                from None
    sample = sample_torus(circle, args.n, sampling=args.sampling, thin=thin, units=args.units,
                          weights=_floats(args.weights, 6, "--weights") if args.weights else None)
    meta = dict(sample.metadata)
    extras = {"jacobi": sample.jacobi, "time": sample.time}
    out, mp = _write(args, sample.points, sample.columns, meta, extras, angles=sample.angles)
    _summary(out, mp, len(sample.points), sample.columns,
             f"; rotation number {circle.rho:.6f} rad, invariance error "
             f"{circle.invariance_error:.1e}, Jacobi drift {meta['jacobi_relative_drift_max']:.1e}")
    return 0


def _run_default(args):
    from ..datasets.default import default_sample

    sample = default_sample(args.n, sampling=args.sampling, units=args.units,
                            recompute=args.recompute)
    pts, cols, meta = sample.points, sample.columns, sample.metadata
    extras = {"jacobi": sample.jacobi, "time": sample.time}
    out, mp = _write(args, pts, cols, meta, extras, angles=sample.angles)
    _summary(out, mp, len(pts), cols,
             f"; invariance error {meta['torus']['invariance_error']:.1e}, Jacobi drift "
             f"{meta['jacobi_relative_drift_max']:.1e}")
    return 0


def _run_orbit(args):
    import numpy as np

    from ..datasets.cr3bp import jacobi
    from ..datasets.periodic import monodromy, stability

    system, orbit = _orbit_from_args(args)
    monodromy(orbit)
    pts = orbit.sample(args.n)
    st = stability(orbit)
    meta = {"generator": "torus_core.datasets.periodic", "orbit": orbit.as_dict(),
            "system": system.as_dict(), "stability": st,
            "sampling": f"{args.n} states at uniform times over one period"}
    t = np.arange(args.n) * orbit.period / args.n
    extras = {"jacobi": jacobi(pts, system.mu), "time": t}
    if args.units == "km":
        pts = system.to_dimensional(pts)
        extras["time"] = t * system.time_s
    out, mp = _write(args, pts, ["x", "y", "z", "vx", "vy", "vz"], meta, extras)
    _summary(out, mp, len(pts), ["x", "y", "z", "vx", "vy", "vz"],
             f"; period {orbit.period:.12f}, closure error {orbit.closure_error:.1e}, "
             f"stability index {st['stability_index']:.4g}")
    return 0


def _run_libration(args):
    from ..datasets.cr3bp import get_system, libration_jacobi, libration_points

    system = get_system(args.system)
    lp, cj = libration_points(system), libration_jacobi(system)
    doc = {"system": system.as_dict(),
           "points": {f"L{i + 1}": {"position": lp[i].tolist(), "jacobi": float(cj[i])}
                      for i in range(5)}}
    text = json.dumps(doc, indent=1)
    if args.output:
        from ..io import write_bytes

        write_bytes(args.output, (text + "\n").encode())
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        print(text)
    return 0


# --------------------------------------------------------------------------- parser

def _add_output(p, required=True):
    p.add_argument("-o", "--output", required=required, metavar="OUT",
                   help="output file: .csv / .tsv (header row of column names) or .npz; "
                        "metadata goes to OUT.json")


def _add_orbit_options(p, family=True):
    g = p.add_argument_group("periodic orbit")
    g.add_argument("--system", default="saturn-enceladus",
                   help="preset (earth-moon, sun-earth, jupiter-europa, saturn-enceladus) or "
                        "a mass parameter mu = m2/(m1+m2) (default saturn-enceladus)")
    if family:
        g.add_argument("--family", choices=["halo", "lyapunov"], default="halo",
                       help="periodic-orbit family (default halo)")
        g.add_argument("--ax", metavar="LENGTH",
                       help="Lyapunov x-amplitude from the libration point: nondimensional or "
                            "with km (default 2 %% of gamma)")
    g.add_argument("--point", type=int, choices=[1, 2], default=2,
                   help="libration point L1 or L2 (default 2)")
    g.add_argument("--branch", choices=["N", "S"], default="S",
                   help="halo branch: N (largest excursion z > 0) or S (z < 0) (default S)")
    g.add_argument("--halo-z0", metavar="LENGTH",
                   help="halo z at its x-z crossing with the largest |z|: nondimensional "
                        "(primaries' distance) or with km, e.g. 700km (default 0.75 gamma, "
                        "gamma = distance of the libration point from the secondary)")
    g.add_argument("--catalogue", metavar="FILE.JSON",
                   help="start from an orbit of a JPL three-body periodic-orbit catalogue file "
                        "(fields x y z vx vy vz jacobi period stability; system.mass_ratio) "
                        "instead of --system/--halo-z0")
    g.add_argument("--row", type=int, help="catalogue row (default: the middle one)")
    g.add_argument("--jacobi", type=float,
                   help="catalogue orbit nearest this Jacobi constant (nondimensional)")
    g.add_argument("--period", type=float,
                   help="catalogue orbit nearest this period (nondimensional)")


GENERATE_HELP = "write a built-in point cloud (synthetic, standard map, CR3BP torus)"
GENERATE_DESCRIPTION = ("Generate point clouds sampled from 2-tori: synthetic tori with known "
                        "angles, 4D coupled standard-map tori and 6D quasi-periodic CR3BP tori "
                        "(the paper's data sources), as CSV or NPZ with named columns.")
#: help and description of each ``generate`` dataset sub-command
DATASET_HELP = {
    "synthetic": (
        "standard / Clifford / flat torus with known angles",
        "Synthetic tori with ground-truth angles (written to the NPZ array 'angles' or "
        "OUT.angles.csv)."),
    "standard-map": (
        "4D coupled standard-map torus (q1 q2 p1 p2)",
        "Regular 2-torus of the 4D coupled standard map p_i' = p_i + K_i/(2 pi) sin(2 pi q_i)"
        " + xi/(2 pi) sin(2 pi (q1 + q2)), q_i' = q_i + p_i' (mod 1). Coordinates are "
        "dimensionless (units of the period 1)."),
    "cr3bp": (
        "6D quasi-periodic CR3BP torus (x y z vx vy vz)",
        "Quasi-periodic torus around a halo (or catalogue) periodic orbit: invariant circle "
        "of the stroboscopic map by GMOS (Newton on Fourier nodes, rotation number unknown), "
        "continued in amplitude, then sampled. Trajectories are one-period arcs restarted on "
        "the invariant circle."),
    "default": (
        "the demo cloud: Saturn-Enceladus southern L2 halo torus",
        "The built-in Saturn-Enceladus quasi-periodic torus (6D), from the shipped invariant-"
        "circle seed."),
    "orbit": (
        "a periodic orbit sampled over one period",
        "Halo or planar Lyapunov orbit by differential correction; prints the period, closure"
        " error and stability index and stores the monodromy eigenvalues in the metadata."),
}


def _add_torus_sampling_options(group, sampling_help):
    """--n, --sampling, --units and --extra-columns of the CR3BP torus datasets."""
    group.add_argument("--n", type=_count, default=3000, help="number of points (approximate)")
    group.add_argument("--sampling", choices=["trajectory", "stroboscopic"],
                       default="trajectory", help=sampling_help)
    _add_units_options(group)


def _add_units_options(group):
    """--units and --extra-columns of the CR3BP datasets."""
    group.add_argument("--units", choices=["nondimensional", "km"], default="nondimensional",
                       help="output units: nondimensional, or km, km/s and s")
    group.add_argument("--extra-columns", action="store_true",
                       help="CSV: append the Jacobi constant and time columns (jacobi, t)")


def _finish_dataset(parser, run):
    """The output options of a dataset parser and the function that writes its files."""
    _add_output(parser)
    parser.set_defaults(func=_with_outputs(run))


def _dataset_parser(sub, name, fmt):
    """One ``generate NAME`` sub-command parser, with its texts from :data:`DATASET_HELP`."""
    help_, description = DATASET_HELP[name]
    return sub.add_parser(name, help=help_, formatter_class=fmt, description=description)


def _no_dataset(args):
    raise InputError("choose a dataset: synthetic, standard-map, cr3bp, default, orbit or "
                     "libration (see 'torus-mesh generate --help')")


def register(subparsers):
    """Add ``generate`` to the torus-mesh CLI."""
    formatter = deferred_help(argparse.RawDescriptionHelpFormatter, systems=_systems_table)
    p = subparsers.add_parser("generate", help=GENERATE_HELP, description=GENERATE_DESCRIPTION,
                              epilog=GENERATE_EPILOG, formatter_class=formatter)
    sub = p.add_subparsers(dest="dataset", metavar="DATASET")
    p.set_defaults(func=_no_dataset)
    fmt = argparse.ArgumentDefaultsHelpFormatter

    s = _dataset_parser(sub, "synthetic", fmt)
    s.add_argument("--shape", choices=["standard", "clifford", "flat"], default="standard",
                   help="standard: torus of revolution in R^3; clifford: in R^4; flat: in R^D")
    s.add_argument("--n", type=_count, default=1000, help="number of points")
    s.add_argument("--dim", type=int, default=6, help="flat torus dimension D (even, >= 4)")
    s.add_argument("--R", type=float, default=2.0, help="standard torus: major radius")
    s.add_argument("--r", type=float, default=1.0, help="standard torus: minor radius")
    s.add_argument("--sampling", choices=["angle", "area"], default="angle",
                   help="standard torus: uniform in the angles or in surface area")
    s.add_argument("--noise", type=_non_negative, default=0.0,
                   help="Gaussian noise standard deviation, in coordinate units")
    s.add_argument("--scale", metavar="W1,...,WD", help="per-column scale factors")
    s.add_argument("--seed", type=int, default=0, help="random seed")
    _finish_dataset(s, _run_synthetic)

    m = _dataset_parser(sub, "standard-map", fmt)
    m.add_argument("--n", type=_count, default=2000, help="number of points (iterations)")
    m.add_argument("--K1", type=float, default=-2.25, help="kick strength K1")
    m.add_argument("--K2", type=float, default=-3.0, help="kick strength K2")
    m.add_argument("--xi", type=float, default=1.0, help="coupling xi")
    m.add_argument("--amplitudes", default="0.03,0.06", metavar="A1,A2",
                   help="normal-mode amplitudes about the elliptic-elliptic fixed point at the "
                        "origin (mod-1 units)")
    m.add_argument("--initial", metavar="Q1,Q2,P1,P2", help="initial state instead")
    m.add_argument("--transient", type=int, default=0, help="iterations dropped first")
    m.add_argument("--wrap", choices=["centered", "unit"], default="centered",
                   help="coordinates mod 1 into [-1/2, 1/2) (centred on the fixed point) or "
                        "[0, 1)")
    m.add_argument("--allow-irregular", action="store_true",
                   help="write the orbit even when it is chaotic or near-resonant")
    _finish_dataset(m, _run_standard_map)

    c = _dataset_parser(sub, "cr3bp", fmt)
    _add_orbit_options(c, family=False)
    g = c.add_argument_group("torus")
    g.add_argument("--amplitude", metavar="LENGTH",
                   help="invariant-circle RMS position radius: nondimensional or with km")
    g.add_argument("--amplitude-fraction", type=float, default=0.3,
                   help="... or as a fraction of the orbit's RMS size (used when --amplitude "
                        "is not given)")
    g.add_argument("--hold", choices=["jacobi", "period"], default="jacobi",
                   help="family parameter held during continuation: the Jacobi constant (T "
                        "solved for) or the stroboscopic time T")
    g.add_argument("--nodes", type=int, default=25, help="invariant-circle nodes (odd)")
    g = c.add_argument_group("sampling")
    _add_torus_sampling_options(g, "uniform time steps along one trajectory, or the invariant "
                                   "circle at many stroboscopic phases")
    g.add_argument("--thin", default="auto",
                   help="auto, never, or an oversampling factor >= 1 followed by farthest-"
                        "point thinning to --n")
    g.add_argument("--weights", metavar="W1,...,W6",
                   help="metric column weights for the spacing rule and thinning")
    g.add_argument("--progress", action="store_true", help="report progress on stderr")
    _finish_dataset(c, _run_cr3bp)

    d = _dataset_parser(sub, "default", fmt)
    _add_torus_sampling_options(d, "trajectory arcs or stroboscopic circles")
    d.add_argument("--recompute", action="store_true",
                   help="solve the invariant circle again instead of using the shipped seed")
    _finish_dataset(d, _run_default)

    o = _dataset_parser(sub, "orbit", fmt)
    _add_orbit_options(o, family=True)
    o.add_argument("--n", type=_count, default=500, help="samples over one period")
    _add_units_options(o)
    _finish_dataset(o, _run_orbit)

    lib = sub.add_parser("libration", help="L1..L5 positions and Jacobi constants (JSON)",
                         description="The five libration points L1..L5 of a CR3BP system "
                                     "(rotating frame, nondimensional) and their Jacobi "
                                     "constants, as JSON on stdout or in -o FILE.",
                         formatter_class=fmt)
    lib.add_argument("--system", default="earth-moon",
                     help="preset name or mass parameter mu")
    _add_output(lib, required=False)
    lib.set_defaults(func=_with_outputs(_run_libration))
    return p
