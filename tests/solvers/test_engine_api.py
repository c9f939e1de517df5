"""The engine's public API for callers that drive it (a planner): groups by label,
parameters, receptions, noise levels, the kind contract's fast-path flags."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gbp_graphs import BetweenKind, RangeKind, loopy_grid

from gbp_gtsam.factors import FactorKind
from gbp_gtsam.factors.inter_robot import InterRobotFactor
from gbp_gtsam.solvers import EngineOptions, GBPEngine, analyse
from gbp_gtsam.solvers.engine import NOISE_FLOOR, noise_levels
from gbp_gtsam.solvers.graph import FactorGroup, Variables


def _grid():
    variables, groups = analyse(*loopy_grid(3, 4, rng=np.random.default_rng(1)))
    return GBPEngine(variables, groups, EngineOptions())


def test_public_names_import_from_the_engine_module():
    from gbp_gtsam.solvers.engine import EngineOptions as E
    from gbp_gtsam.solvers.engine import GBPDivergenceError, GBPEngine

    assert E is EngineOptions and issubclass(GBPDivergenceError, FloatingPointError)
    assert GBPEngine.__module__ == "gbp_gtsam.solvers.engine.coordinator"


def test_group_index_by_label_and_by_position():
    eng = _grid()
    labels = [gs.g.label for gs in eng.groups]
    for i, label in enumerate(labels):
        assert eng.group_index(label) == i
        assert eng.group_index(i - len(labels)) == i
        assert eng.group(label) is eng.groups[i]
    with pytest.raises(KeyError, match="no group labelled 'nope'"):
        eng.group_index("nope")
    with pytest.raises(IndexError, match="out of range"):
        eng.group_index(len(labels))


def test_a_label_naming_two_groups_is_refused():
    kind = BetweenKind(d=2)
    var = Variables(np.arange(3), np.full(3, 2), np.ones(3, bool), [np.zeros(2)] * 3)
    z = {"z": np.zeros((1, 2))}
    groups = [FactorGroup("same", (2, 2), [[0, 1]], kind=kind, params=dict(z)) for _ in "ab"]
    eng = GBPEngine(var, groups)
    with pytest.raises(KeyError, match="2 groups labelled 'same'"):
        eng.group_index("same")


def _between_engine():
    kind = BetweenKind(d=2)
    V = 4
    var = Variables(np.arange(V), np.full(V, 2), np.ones(V, bool), [np.zeros(2)] * V)
    z = np.arange(6, dtype=float).reshape(3, 2)
    group = FactorGroup("between", (2, 2), [[0, 1], [1, 2], [2, 3]], kind=kind, params={"z": z})
    return GBPEngine(var, [group])


def test_group_params_are_read_only_and_set_in_place():
    eng = _between_engine()
    params = eng.group_params("between")
    z = params["z"]
    with pytest.raises(TypeError):
        params["z"] = np.zeros((3, 2))  # type: ignore[index]
    eng.set_group_params("between", np.array([1]), z=np.array([[9.0, 8.0]]))
    assert z is eng.group_params(0)["z"]  # written in place
    np.testing.assert_array_equal(z, [[0, 1], [9, 8], [4, 5]])
    eng.set_group_params("between", z=np.ones((3, 2)))
    np.testing.assert_array_equal(z, np.ones((3, 2)))
    with pytest.raises(KeyError, match="no parameter 'dt'"):
        eng.set_group_params("between", dt=np.ones(3))
    with pytest.raises(ValueError, match=r"shape \(2, 2\) for rows of shape \(3, 2\)"):
        eng.set_group_params("between", z=np.ones((2, 2)))


def test_new_parameters_take_effect_at_the_next_linearization():
    """A between factor's measurement set before its first linearization: its potential's
    information is ``Jᵀ Λ z`` (``J = [-I, I]``, ``Λ = I/σ²``), from the new ``z``."""
    eng = _grid()
    gi = eng.group_index("test-between")
    old = eng.group_params(gi)["z"].copy()
    eng.set_group_params("test-between", z=old + 1.0)
    eng.iterate()
    gs = eng.groups[gi]
    np.testing.assert_allclose(gs.pot_eta[2:], (old + 1.0).T / 0.3**2, rtol=1e-12)
    np.testing.assert_allclose(gs.pot_eta[:2], -(old + 1.0).T / 0.3**2, rtol=1e-12)


def test_refresh_incoming_is_belief_minus_own_message():
    eng = _grid()
    for _ in range(3):
        eng.iterate()
    gi = next(i for i, gs in enumerate(eng.groups) if len(gs.g.dims) == 2)
    gs = eng.groups[gi]
    cl = eng.classes[gs.cls[0]]
    rows = np.array([0, 2, 5])
    out = eng.refresh_incoming(gi, rows)
    for s in (0, 1):
        cols = gs.off[s] + rows
        want = cl.bel[:, cl.target[cols]] - cl.msg[:, cols]
        np.testing.assert_array_equal(np.concatenate(out[s]), want)
        np.testing.assert_array_equal(eng.incoming(gi, s, rows), want)
    # a refresh mask keeps what was received before
    before = eng.incoming(gi, 0)
    eng.iterate()
    keep = np.ones(cl.target.size, dtype=bool)
    keep[gs.off[0] + rows] = False
    eng.refresh_incoming(gi, refresh={gs.cls[0]: keep})
    np.testing.assert_array_equal(eng.incoming(gi, 0, rows), before[:, rows])


def test_a_kept_reception_is_what_a_stale_factor_uses():
    """Incoming messages set by hand and held by a refresh mask give the message of the
    factor's potential combined with them (closed form for a between factor)."""
    eng = _between_engine()
    eng.iterate()
    gs = eng.groups[0]
    cl = eng.classes[0]
    T = cl.T
    x = np.zeros((T + 2, 1))
    x[:T][cl.iu == cl.ju] = 4.0  # precision 4 I on slot 0 of factor 1
    x[T:] = np.array([[8.0], [-4.0]])  # mean (2, -1)
    eng.set_incoming("between", 0, np.array([1]), x)
    np.testing.assert_array_equal(eng.incoming("between", 0, np.array([1])), x)
    keep = np.ones(cl.target.size, dtype=bool)
    keep[gs.off[0] + 1] = False
    eng.iterate(refresh={0: keep})
    # message to slot 1: N(mean + z, Σ_inc + Σ_f), Σ_f = σ² I = 0.25 I
    lam = 1.0 / (0.25 + 0.25)
    col = gs.off[1] + 1
    z = eng.group_params(0)["z"][1]
    np.testing.assert_allclose(cl.msg_lam[:, col], np.where(cl.iu == cl.ju, lam, 0.0))
    np.testing.assert_allclose(cl.msg_eta[:, col], lam * (np.array([2.0, -1.0]) + z))
    with pytest.raises(ValueError, match="incoming messages of shape"):
        eng.set_incoming("between", 0, np.array([1, 2]), x)


def test_noise_levels_are_the_floor_times_the_slots_largest_entry():
    rng = np.random.default_rng(3)
    lam = rng.normal(size=(6, 6, 5))
    out = noise_levels(lam, (2, 4))
    np.testing.assert_array_equal(out[0], NOISE_FLOOR * np.abs(lam[:2, :2]).max(axis=(0, 1)))
    np.testing.assert_array_equal(out[1], NOISE_FLOOR * np.abs(lam[2:, 2:]).max(axis=(0, 1)))
    eng = _between_engine()
    P = np.stack([np.eye(4) * (k + 1) for k in range(3)], axis=-1)
    eng.load_potentials("between", P, np.zeros((4, 3)))
    for a, b in zip(eng.groups[0].noise, noise_levels(P, (2, 2)), strict=True):
        np.testing.assert_array_equal(a, b)


def test_replace_and_redefine_rows_by_label():
    eng = _between_engine()
    eng.iterate()
    kind = BetweenKind(d=2)
    new = FactorGroup("between", (2, 2), [[0, 1]], kind=kind, params={"z": np.ones((1, 2))})
    old, arrays = eng.replace_group("between", new)
    assert old.g.size == 3 and eng.group("between").g.size == 1 and len(arrays) == 1
    eng.set_group_rows(
        "between", [0], [[2, 3]], [[True, True]], [[0, 1]], {"z": np.full((1, 2), 2.0)}
    )
    assert eng.groups[0].g.var.tolist() == [[2, 3]]
    assert not eng.groups[0].linearized.any()
    eng.refresh_beliefs()
    eng.iterate()
    cl = eng.classes[0]
    np.testing.assert_array_equal(cl.target, [2, 3])


def test_kind_fast_path_flags_and_default_batch_last():
    """A kind declares a fast path by overriding it; the defaults give linearize()'s
    numbers (the built-in between kind's own batch-last path as the reference)."""
    from gbp_gtsam.factors.builtin import translate

    assert not InterRobotFactor().has_rank1_potentials
    assert not InterRobotFactor().has_linearize_batch_last
    assert not RangeKind().has_rank1_potentials and not RangeKind().has_linearize_batch_last

    f = gtsam.BetweenFactorVector(
        0, 1, np.array([1.0, 2.0]), gtsam.noiseModel.Diagonal.Sigmas(np.array([0.1, 0.3]))
    )
    kind, params = translate(f)
    assert kind.has_linearize_batch_last
    rng = np.random.default_rng(5)
    B = 7
    xs = [rng.normal(size=(B, 2)), rng.normal(size=(B, 2))]
    p = {k: np.repeat(np.asarray(v)[None], B, axis=0) for k, v in params.items()}
    x0 = np.concatenate(xs, axis=1).T
    fast = kind.linearize_batch_last(xs, p, x0)
    slow = FactorKind.linearize_batch_last(kind, xs, p, x0)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_inter_robot_geometry_is_the_separation_and_direction():
    k = InterRobotFactor()
    xa = np.array([[3.0, 4.0, 0, 0], [1.0, 1.0, 1.0, 0.0]])
    xb = np.array([[0.0, 0.0, 0, 0], [1.0, 1.0, 0.0, 0.0]])  # second pair coincident
    rho, u, d_safe = k.geometry((xa, xb), {"d_safe": np.array([6.0, 2.0])})
    np.testing.assert_allclose(rho, [5.0, 0.0])
    np.testing.assert_allclose(u, [[0.6, 0.8], [1.0, 0.0]])  # (coincident: velocity)
    np.testing.assert_array_equal(d_safe, [6.0, 2.0])
    with pytest.raises(ValueError, match="d_safe must be positive"):
        k.geometry((xa, xb), {"d_safe": np.array([0.0, 1.0])})
