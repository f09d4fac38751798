"""The DEM kernel interface (issue 26 item 1): typed records, no wide kernels, no positional constants."""

import importlib
import inspect
import pkgutil

import numpy as np
from numba.core.registry import CPUDispatcher

import granbench.dem as dem
from granbench.cases.derived import contact_parameters
from granbench.cases.loader import load_case
from granbench.dem import records
from granbench.dem.system import System, Wall

MAX_ARGS = 13      # "about a dozen" (issue 26); the widest is neighbours._scan (13), the cell-list scan


def _compiled_functions():
    for m in pkgutil.iter_modules(dem.__path__):
        mod = importlib.import_module(f"granbench.dem.{m.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == mod.__name__:
                yield f"{m.name}.{name}", obj


def test_no_compiled_function_takes_more_than_a_dozen_arguments():
    found = dict(_compiled_functions())
    assert {"pairs.pair_forces", "accumulate.gather", "stepper.advance", "integrate.kick_drift",
            "law.contact_law", "geometry.panel", "bodies.update_poses"} <= set(found)
    wide = {k: len(inspect.signature(f.py_func).parameters) for k, f in found.items()
            if len(inspect.signature(f.py_func).parameters) > MAX_ARGS}
    assert not wide, wide


def test_the_parameter_table_is_read_by_name_in_one_place():
    """law_from takes cases.derived.contact_parameters' named arrays as they are, and the stacked
    (7, M, M) shorthand row by row in PARAMETER_ROWS' order: the same Law (a two-material case, so a
    wrong row or a transposed pair would show); a missing name or a non-square table is refused."""
    case = load_case("sphere_pair:double")
    p = contact_parameters(case.contact, case.grain_materials)
    law = records.law_from(p, 0, 0, 0.0, 0.0)
    stacked = records.law_from(np.stack([p[k] for k in records.PARAMETER_ROWS]), 0, 0, 0.0, 0.0)
    for name in records.PARAMETER_ROWS:
        np.testing.assert_array_equal(getattr(law, name), p[name])
        np.testing.assert_array_equal(getattr(stacked, name), p[name])
    assert law.kn_c.shape == (2, 2) and law.gn[0, 0] != law.gn[1, 1]        # the two materials differ
    for bad, err in (({k: v for k, v in p.items() if k != "mu"}, KeyError), (np.zeros((7, 2, 3)), ValueError)):
        try:
            records.law_from(bad, 0, 0, 0.0, 0.0)
        except err:
            pass
        else:
            raise AssertionError(f"{err.__name__} expected")


def test_system_state_is_named_and_round_trips_through_its_arrays():
    s = System(np.array([[0.0, 0.0, 0.004], [0.009, 0.0, 0.004]]), np.array([0.005, 0.005]), density=2650.0,
               kn=4e5, ks=1e5, beta=0.3, mu=0.5, walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.4)],
               gravity=(0, 0, -9.81), dt=1e-5, skin=0.003)
    assert isinstance(s.state, records.State) and not isinstance(s.state, dict)
    arrays = s.state.arrays()
    assert tuple(arrays) == records.State.names() and len(arrays) == 25
    assert arrays["pos"] is s.state.pos
    g = s.state.grains()
    assert g.pos is s.state.pos and g.force is s.state.force
    try:
        s.state.update({"positions": np.zeros((2, 3))})
    except KeyError as e:
        assert "positions" in str(e)
    else:
        raise AssertionError("an unknown state array must be refused")
    grains, pairs, prim, sums, step = s.records()
    assert prim.hist is s.state.whist and prim.active is s.state.w_active and pairs.i is s.state.pair_i
    assert step.dt == s.dt and sums.nbins == s.nbins
    assert prim.shape.tolist() == [records.SHAPES.index("panel")]


def test_a_wall_of_an_unknown_shape_is_refused_by_name():
    try:
        System(np.zeros((1, 3)), np.array([0.005]), density=2650.0, kn=4e5, ks=1e5, beta=0.3, mu=0.5,
               walls=[Wall("w", (0, 0, -1), (0, 0, 1), 0.4, shape="cone")], gravity=(0, 0, 0), dt=1e-5, skin=0.003)
    except ValueError as e:
        assert "'w'" in str(e) and "'cone'" in str(e) and "sphere" in str(e)
    else:
        raise AssertionError("a cone primitive must be refused")
