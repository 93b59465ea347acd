"""``jaxgear params`` and ``jaxgear dofs``: a rig's parameters (TOML, with provenance)
and its DOF table."""

from __future__ import annotations


def add_parsers(sub) -> None:
    from ..rigs import DEFAULT_RIG, rig_names

    names = ", ".join(rig_names())
    q = sub.add_parser("params", help="print a rig's parameters as TOML")
    q.add_argument(
        "--rig", default=DEFAULT_RIG, help=f"built-in rig: {names} (default {DEFAULT_RIG})"
    )
    q.add_argument(
        "--fittable",
        action="store_true",
        help="only the rig parameters `jaxgear fit` trains by default (it also fits the "
        "excitation level operating.force_psd, which it turns on)",
    )
    q.set_defaults(handler=run_params)
    d = sub.add_parser("dofs", help="print a rig's DOF table")
    d.add_argument(
        "--rig", default=DEFAULT_RIG, help=f"built-in rig: {names} (default {DEFAULT_RIG})"
    )
    d.set_defaults(handler=run_dofs)


def run_params(a) -> None:
    import jaxgear as jg

    from .._params import fittable_paths

    rig = jg.rig(a.rig)
    print(jg.to_toml(rig, only=fittable_paths(rig) if a.fittable else None), end="")


def run_dofs(a) -> None:
    import jaxgear as jg

    table = jg.dof_table(jg.rig(a.rig))
    width = max(len(d.name) for d in table)
    print(f"{'index':>5}  {'name':<{width}}  unit  meaning")
    for i, d in enumerate(table):
        print(f"{i:>5}  {d.name:<{width}}  {d.unit:<4}  {d.meaning}")
    print(f"total: {len(table)} DOFs")
