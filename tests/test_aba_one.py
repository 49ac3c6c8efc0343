"""The one-member ABA and RNEA of a single run on the compiled step (afcontrol.simulation.aba_one) against Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from afcontrol.plant import RandomError
from afcontrol.simulation.aba import TreeModel, aba_lanes, rnea_lanes
from afcontrol.simulation.aba_one import aba_one, dynamics_functions, rnea_one
from test_batch import TREE_URDF


def _models(two_link, panda):
    tree = pin.buildModelFromXML(TREE_URDF)  # a branched tree: RZ, PrismaticUnaligned, RevoluteUnaligned, PX
    assert list(tree.parents) == [0, 0, 1, 1, 3]
    return [two_link.model, panda.model, tree]


def test_one_member_aba_equals_pinocchio(two_link, panda):
    """q̈ = ABA(q, q̇, τ) against pin.aba, with perturbed inertias and an armature, at random states."""
    rng = np.random.default_rng(11)
    for model in _models(two_link, panda):
        n = model.nv
        for k in range(5):
            plant = RandomError(0.3, 0.02, 0.3).apply(model, np.random.default_rng(k))
            plant.armature = rng.uniform(0.0, 0.2, n)
            tree = TreeModel(plant, [plant])
            Q, V, T = rng.uniform(-2, 2, (1, n)), rng.uniform(-3, 3, (1, n)), rng.uniform(-20, 20, (1, n))
            A = np.full((1, n), np.nan)
            aba_one(Q, V, T, A, *tree.arrays)
            ref = pin.aba(plant, plant.createData(), Q[0], V[0], T[0])
            assert np.abs(A[0] - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())


def test_one_member_rnea_equals_pinocchio(two_link, panda):
    """τ = RNEA(q, q̇, q̈) = M q̈ + h against pin.rnea (armature included), and RNEA(ABA(τ)) = τ."""
    rng = np.random.default_rng(12)
    for model in _models(two_link, panda):
        n = model.nv
        plant = RandomError(0.3, 0.02, 0.3).apply(model, np.random.default_rng(4))
        plant.armature = rng.uniform(0.0, 0.2, n)
        tree = TreeModel(plant, [plant])
        Q, V, D = rng.uniform(-2, 2, (1, n)), rng.uniform(-3, 3, (1, n)), rng.uniform(-9, 9, (1, n))
        T = np.full((1, n), np.nan)
        rnea_one(Q, V, D, T, *tree.arrays)
        data = plant.createData()
        ref = pin.rnea(plant, data, Q[0], V[0], D[0])  # Pinocchio adds the armature term
        assert np.abs(T[0] - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
        back = np.zeros((1, n))
        aba_one(Q, V, T, back, *tree.arrays)
        assert np.abs(back - D).max() <= 1e-9 * max(1.0, np.abs(D).max())


def test_the_step_takes_one_member_leaves_for_a_single_run_and_lanes_for_a_batch():
    assert dynamics_functions(True) == (aba_one, rnea_one)
    assert dynamics_functions(False) == (aba_lanes, rnea_lanes)


def test_the_compiled_step_and_its_leaves_count_no_references():
    """The step, the plant step and every leaf are compiled without numba's reference counting (``_nrt=False``:
    about 1.5 µs a control step of a single run went to it); numba then refuses any allocation in them."""
    import numba
    import pytest

    from afcontrol.simulation import fused, lane_kernels, sensing

    leaves = [fused.advance, fused._plant_step, aba_one, rnea_one, lane_kernels.hold_torque, lane_kernels.plant_torque,
              lane_kernels.applied_torque, lane_kernels.rk4_stage, lane_kernels.rk4_update,
              lane_kernels.euler_update_rows, lane_kernels.log_rows, sensing.measure_rows, sensing.actuate_rows,
              sensing.lag_rows, sensing.log_sensing_rows]
    assert [f.targetoptions.get("_nrt") for f in leaves] == [False] * len(leaves)

    @numba.njit(_nrt=False)
    def allocates(n):
        return np.zeros(n).sum()

    with pytest.raises(numba.core.errors.TypingError):
        allocates(3)


def test_aba_at_rows_is_the_one_member_aba_at_every_row_on_any_threads(panda):
    """f's ABA after a compiled run: K states at once, split over threads, each row as ``pin.aba``."""
    from afcontrol.simulation.aba_one import aba_at_rows

    model, rng = panda.model, np.random.default_rng(13)
    tree = TreeModel(model, [model])
    for K, threads in ((7, 2), (7, 1), (1, 2), (0, 2), (5, 3)):
        Q, V, T = rng.uniform(-2, 2, (K, 7)), rng.uniform(-3, 3, (K, 7)), rng.uniform(-20, 20, (K, 7))
        out = aba_at_rows(tree, Q, V, T, threads=threads)
        assert out.shape == (K, 7)
        for k in range(K):
            ref = pin.aba(model, model.createData(), Q[k], V[k], T[k])
            assert np.abs(out[k] - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
