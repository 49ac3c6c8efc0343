"""Plant(base=...): a true robot with a model of its own (same joints), and what the batch does with it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from afcontrol.errors import ModelError
from afcontrol.model import load_robot
from afcontrol.model.planar import planar_arm_urdf
from afcontrol.plant import Plant, ScaleError
from afcontrol.plant.export import plant_urdf

import closed_form as cf
from conftest import raises_exactly


def test_base_model_gives_the_plant_that_models_M(two_link):
    other = load_robot(planar_arm_urdf(2, [1.0, 1.0], [1.5, 0.7]))
    plant = Plant(two_link, base=other.model)
    q = np.array([0.4, -1.1])
    np.testing.assert_allclose(plant.mass_matrix(q), cf.mass_matrix(q, m1=1.5, m2=0.7), rtol=1e-12)
    np.testing.assert_allclose(two_link.mass_matrix(q), cf.mass_matrix(q), rtol=1e-12)  # nominal untouched
    assert not plant.base_is_nominal and Plant(two_link).base_is_nominal
    scaled = Plant(two_link, base=other.model, error=ScaleError(0.5))  # the error applies on top of the base
    np.testing.assert_allclose(scaled.mass_matrix(q), 1.5 * cf.mass_matrix(q, m1=1.5, m2=0.7), rtol=1e-12)


def test_base_with_other_joints_is_refused(two_link, panda):
    with raises_exactly(ModelError, "the plant's base model does not have the joints of two_link: "
                                    "it has 7 movable joints, expected 2 (joint1, joint2)"):
        Plant(two_link, base=panda.model)


def test_armature_only_in_the_plant(two_link):
    base = pin.Model(two_link.model)
    base.armature = np.array([0.2, 0.1])
    plant = Plant(two_link, base=base)
    q = np.array([0.3, 0.9])
    np.testing.assert_allclose(plant.mass_matrix(q) - two_link.mass_matrix(q), np.diag([0.2, 0.1]), atol=1e-14)
    with raises_exactly(ModelError, "the plant has a base model of its own (plant.source or armature outside the "
                                    "model), which a URDF of the nominal arm's joints cannot carry; export that "
                                    "model's URDF instead"):
        plant_urdf(plant, two_link)
    with raises_exactly(ModelError, "the plant has armature (rotor inertia), which a URDF cannot carry"):
        plant_urdf(Plant(load_robot(planar_arm_urdf(2), armature=0.1)), load_robot(planar_arm_urdf(2), armature=0.1))
