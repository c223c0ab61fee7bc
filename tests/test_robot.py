"""The Robot pytree: presets, validation, dtype handling, the seed's mass model."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin as jk
from jaxkin.models.ur import RATED_PAYLOAD


@pytest.mark.parametrize("name", list(jk.PRESETS))
def test_presets_are_valid_ur_models(name):
    r = jk.PRESETS[name]()
    assert r.name == name and r.family == "ur"
    assert r.d.shape == (6,) and r.link_inertia.shape == (6, 3, 3)
    assert np.all(np.asarray(r.q_max) == -np.asarray(r.q_min))
    assert float(r.q_max[2]) == pytest.approx(np.pi)  # the elbow is blocked beyond ±π
    assert np.all(np.linalg.eigvalsh(np.asarray(r.link_inertia)) > 0)
    assert RATED_PAYLOAD[name] > 0


def test_ur5e_published_numbers():
    r = jk.ur5e()
    np.testing.assert_allclose(r.d, [0.1625, 0, 0, 0.1333, 0.0997, 0.0996])
    np.testing.assert_allclose(r.a, [0, -0.425, -0.3922, 0, 0, 0])
    np.testing.assert_allclose(r.qd_max, np.pi)
    np.testing.assert_allclose(r.tau_max, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(r.link_mass, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
    assert float(jnp.sum(r.link_mass)) == pytest.approx(17.7, abs=0.01)


def test_inertia_frames_agree_with_the_urdf_centres_of_mass():
    """The URDF→DH rotation used for the inertias maps UR's DH centres of mass onto the
    URDF ones of the ROS description (links 1, 4, 5, 6, whose frames share an origin)."""
    from jaxkin.models.ur import _R_DH_TO_URDF

    com_dh = np.asarray(jk.ur5e().link_com)
    com_urdf = {
        0: (0.0, -0.00193, -0.02561),
        3: (0.0, -0.01634, -0.0018),
        4: (0.0, 0.01634, -0.0018),
        5: (0.0, 0.0, -0.001159),
    }
    for i, ref in com_urdf.items():
        np.testing.assert_allclose(_R_DH_TO_URDF[i] @ com_dh[i], ref, atol=1e-12)


def test_robot_is_a_pytree_with_static_name():
    r = jk.ur5e()
    leaves, treedef = jax.tree_util.tree_flatten(r)
    assert len(leaves) == 15  # T_links, 10 limits/inertials/tool/payload, the DH table (4)
    r2 = jax.tree_util.tree_unflatten(treedef, leaves)
    assert r2.name == "ur5e" and r2.family == "ur"
    # passes through jit as an argument
    x = jax.jit(lambda rb: rb.a[1] * 2)(r)
    assert float(x) == pytest.approx(-0.85)


def test_astype_and_replace():
    r = jk.ur5e()
    r32 = r.astype(jnp.float32)
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree_util.tree_leaves(r32))
    r1 = r32.replace(payload_mass=1.0)
    assert r1.dtype == jnp.float32 and float(r1.payload_mass) == 1.0
    with pytest.raises(ValueError, match="payload_mass must be non-negative"):
        r.replace(payload_mass=-1.0)


def _good():
    r = jk.ur5e()
    fields = ("d", "a", "alpha", "theta_offset", "q_min", "q_max", "qd_max", "tau_max")
    fields += ("link_mass", "link_com", "link_inertia", "T_flange_tool", "payload_mass")
    return {f: np.asarray(getattr(r, f)) for f in fields + ("payload_com",)}


@pytest.mark.parametrize(
    "change, message",
    [
        (
            dict(a=np.zeros(5)),
            r"DH table must have one entry per joint \(shape \(n,\)\), got d \(6,\), a \(5,\)",
        ),
        (dict(a=np.full(6, np.nan)), r"Robot\.dh\.a must be finite"),
        (dict(q_min=np.full(6, 1.0), q_max=np.full(6, 1.0)), r"q_min must be < Robot\.q_max"),
        (dict(qd_max=-np.ones(6)), r"Robot\.qd_max must be positive"),
        (dict(tau_max=np.zeros(6)), r"Robot\.tau_max must be positive"),
        (dict(link_mass=-np.ones(6)), r"Robot\.link_mass must be non-negative"),
        (dict(link_inertia=np.triu(np.ones((6, 3, 3)))), r"link_inertia must be symmetric"),
        (dict(link_inertia=-np.eye(3)[None].repeat(6, 0)), "positive semi-definite"),
        (dict(T_flange_tool=2 * np.eye(4)), "T_flange_tool must be a rigid transform"),
        (dict(T_flange_tool=np.diag([1.0, 1.0, -1.0, 1.0])), "determinant"),
        (dict(link_com=np.zeros((6, 2))), r"Robot\.link_com must have shape \(6, 3\)"),
        (dict(d=np.array(["a"] * 6)), r"Robot\.dh\.d must be numeric"),
    ],
)
def test_malformed_robot_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        jk.make_robot(**{**_good(), **change})


def test_ur_family_structure_is_checked():
    fields = _good()
    fields["alpha"] = np.zeros(6)
    jk.make_robot(**fields)  # a generic arm is fine
    with pytest.raises(ValueError, match="family='ur' needs"):
        jk.make_robot(**fields, family="ur")


def test_simplified_mass_model_centres_are_joint_midpoints():
    r = jk.ur5e()
    s = jk.simplified_mass_model(r)
    np.testing.assert_allclose(s.link_mass, float(np.sum(r.link_mass)) / 6)
    np.testing.assert_allclose(s.link_inertia, 0.0)
    q = np.random.default_rng(0).uniform(-3, 3, 6)
    frames = np.asarray(jk.fk_frames(s, q))
    for i in range(6):
        com_world = frames[i + 1] @ np.append(np.asarray(s.link_com[i]), 1.0)
        midpoint = 0.5 * (frames[i][:3, 3] + frames[i + 1][:3, 3])
        np.testing.assert_allclose(com_world[:3], midpoint, atol=1e-12)
    assert float(jk.simplified_mass_model(r, link_mass=2.0).link_mass[0]) == 2.0
