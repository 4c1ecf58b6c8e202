"""The compiled geometry (sim/compiled.py) against numpy formulations written from the same
definitions, bit for bit (``same_bits``: -0.0 told from 0.0, NaN in the same places).

The ray intervals, the best response, the Newton roots and the separation intervals have their
own references in test_world.py, test_follower.py and test_group.py (the frozen pre-speed-up
copy and brute force); here are the kernels those do not reach."""

import numpy as np
import pytest
from follower_reference import same_bits
from hypothesis import given, settings
from hypothesis import strategies as st

from stackguide.control.lead import _PROBES, GridLookup
from stackguide.sim import compiled
from stackguide.sim.backend import NUMPY
from stackguide.sim.world import World, unicycle, unicycle_step

SPECIAL = [0.0, -0.0, np.nan, np.inf, -np.inf, 1.0, -1.0]


@pytest.mark.parametrize("a", SPECIAL)
@pytest.mark.parametrize("b", SPECIAL)
def test_min_and_max_break_ties_and_keep_nan_as_numpy_does(a, b):
    assert same_bits(np.float64(compiled._min(a, b)), np.minimum(np.float64(a), np.float64(b)))
    assert same_bits(np.float64(compiled._max(a, b)), np.maximum(np.float64(a), np.float64(b)))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300))
def test_the_unicycle_step_is_the_numpy_backends_formula(seed, n):
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(0, 10, (n, 2)), rng.normal(size=(n, 2))])
    u = rng.uniform(-3, 3, (n, 2))
    x[rng.random(n) < 0.1] = np.nan
    u[rng.random(n) < 0.1, 0] = 0.0
    want = NUMPY.stack(unicycle(NUMPY.split(x), NUMPY.split(u), 0.2, NUMPY))
    assert same_bits(unicycle_step(x, u, 0.2), want)
    # leading axes and broadcasting, as World.step is called
    assert same_bits(unicycle_step(x.reshape(-1, 1, 4), u[:1], 0.2)[:, 0],
                     NUMPY.stack(unicycle(NUMPY.split(x), NUMPY.split(
                         np.broadcast_to(u[:1], u.shape)), 0.2, NUMPY)))


def test_the_grid_lookup_is_the_bilinear_patch_of_its_cell():
    rng = np.random.default_rng(3)
    table = rng.normal(size=(12, 12, 3))
    look = GridLookup(table, 0.5, 0.25)
    p = rng.uniform(-1, 7, (500, 2))  # some outside the grid: clamped to its edge
    g = np.minimum(np.maximum((p - 0.25) * (1.0 / 0.5), 0.0), 11 - 1e-9)
    i = g.astype(np.intp)
    fx, fy = (g - i)[:, :1], (g - i)[:, 1:]
    t00, t10 = table[i[:, 0], i[:, 1]], table[i[:, 0] + 1, i[:, 1]]
    t01, t11 = table[i[:, 0], i[:, 1] + 1], table[i[:, 0] + 1, i[:, 1] + 1]
    want = t00 + fx * (t10 - t00) + fy * ((t01 - t00) + fx * (t11 - t10 - t01 + t00))
    assert same_bits(look(p), want)


def test_the_clearance_normal_is_the_central_difference_of_the_exact_clearance():
    world = World()
    rng = np.random.default_rng(4)
    p = rng.uniform(0.1, 9.9, (400, 2))
    arrays = world.obstacle_arrays
    c, nx, ny = compiled.clearance_normal(p, _PROBES, world.lower, world.upper, arrays.kind,
                                          arrays.centre, arrays.scale, arrays.big)
    probe = (p[None] + _PROBES[:, None]).reshape(-1, 2)
    walls = np.minimum(probe - world.lower, world.upper - probe).min(axis=-1)
    at = np.minimum(world.min_clearance(probe), walls).reshape(len(_PROBES), len(p))
    gx, gy = at[1] - at[2], at[3] - at[4]
    norm = np.maximum(np.hypot(gx, gy), 1e-12)
    assert same_bits(c, at[0]) and same_bits(nx, gx / norm) and same_bits(ny, gy / norm)


def test_numba_is_imported_only_by_a_process_that_calls_a_kernel():
    import subprocess
    import sys

    code = ("import sys, numpy as np; import stackguide.sim.follower; "
            "from stackguide.sim.world import World; a = 'numba' in sys.modules; "
            "World().max_free_step(np.ones((1, 2)), np.ones((1, 2)), 0.1); "
            "print(a, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "True"]
