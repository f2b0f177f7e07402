"""Regenerate the shipped invariant-circle seed of the demo torus:

    python -m torus_core.datasets.make_seed

Solves DEFAULT_SPEC (torus_core/datasets/default.py) from scratch -- southern L2 halo of
Saturn-Enceladus by differential correction, GMOS invariant circle continued in amplitude --
and rewrites torus_core/datasets/enceladus_seed.py (about 20-30 s).
"""
import sys

from .default import SEED_PATH, write_seed


def main() -> int:
    circle = write_seed()
    print(f"wrote {SEED_PATH}: {circle.n_nodes} nodes, rho = {circle.rho:.12f} rad, "
          f"invariance error {circle.invariance_error:.2e}, solved in "
          f"{circle.info.get('solve_seconds', float('nan')):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
