"""How jaxgear draws its random numbers: the slip and excitation knots.

JAX's threefry generator has two forms of its bit stream: "partitionable" (the
default since jax 0.5, made for arrays sharded across devices) and the original one.
On the CPU the partitionable form makes a program's compilation much dearer: its
random draws alone compiled in 5-12 s against 1-6 s for the original form (a vmap of
4 uniform draws over 8 keys, jax 0.10, 2-core machine under load), and every
simulation program holds such draws. jaxgear draws with the original form whatever
the global setting, so a seed gives the same slips and excitation in every process.
"""

from __future__ import annotations

import jax


def draws():
    """Context in which jaxgear makes its random draws (threefry, original form)."""
    return jax.threefry_partitionable(False)
