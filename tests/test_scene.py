"""Scene configuration: defaults, overrides, validation messages, pytree behaviour."""

import math
import tomllib
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import kinematics
from jaxkin.scene import (
    SCHEMA,
    Scene,
    SceneError,
    default_scene,
    load_scene,
    load_scene_file,
    robot_for,
    scene_from_dict,
)


def test_defaults_are_the_design_values():
    s = default_scene()
    assert s.robot == "ur5e" and s.direction == 1
    assert s.conveyor_speed == 0.10 and s.x0 == -0.15 and s.door_y == 0.40
    assert s.side == 0.40 and np.allclose(s.bottom_centre, [0.0, -0.10])
    assert s.T == 3.0 and s.dt == 0.01 and s.n_samples == 301
    assert (s.standoff_min, s.standoff_nominal, s.standoff_max) == (0.05, 0.10, 0.20)
    assert s.floor_z == -0.50 and s.margin == 0.03
    assert s.payload_kg == 1.0 and s.rated_payload_kg == 5.0
    assert np.allclose(s.base_xyz, 0.0) and s.base_yaw == 0.0
    assert s.verify_hz >= 1000.0


def test_schema_matches_shipped_defaults_exactly():
    text = resources.files("jaxkin").joinpath("scene_default.toml").read_text()
    cfg = tomllib.loads(text)
    keys = {f"{sec}.{k}" for sec, table in cfg.items() for k in table}
    assert keys == set(SCHEMA), keys ^ set(SCHEMA)


def test_override_changes_only_that_value():
    s = load_scene("[conveyor]\nspeed_mps = 0.2\n[base]\nyaw_deg = 90\n")
    assert s.conveyor_speed == 0.2 and math.isclose(s.base_yaw, math.pi / 2)
    assert s.door_y == default_scene().door_y


def test_load_file(tmp_path):
    p = tmp_path / "scene.toml"
    p.write_text("[door]\nplane_y_m = 0.5\n")
    assert load_scene_file(p).door_y == 0.5
    with pytest.raises(SceneError, match="cannot read scene config"):
        load_scene_file(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("[conveyor]\nspeedd = 1.0", r"unknown scene key 'conveyor.speedd'.*speed_mps"),
        ("[paint]\nx = 1", r"unknown scene section 'paint'"),
        ("[conveyor]\nspeed_mps = -0.1", r"'conveyor.speed_mps' must be in \[0, 2\] m/s, got -0.1"),
        ("[standoff]\nnominal_m = 0.6", r"'standoff.nominal_m' must be in \[0, 0.5\] m"),
        ("[standoff]\nmin_m = -0.01", r"'standoff.min_m' must be in \[0, 0.5\] m"),
        ("[standoff]\nnominal_m = 0.3", r"'standoff.nominal_m' must lie in .*0.05, 0.2"),
        ("[timing]\ndt_s = 0.007", r"'timing.dt_s' must divide timing.T_s"),
        ("[timing]\nT_s = 0.0", r"'timing.T_s' must be in \(0, 60\] s"),
        ("[timing]\nT_s = '3'", r"'timing.T_s' must be a number .* got str"),
        ("[timing]\nverify_hz = 500.0", r"'timing.verify_hz' must be in \[1000, 20000\] Hz"),
        (
            "[timing]\ncorner_blend_s = 1.5",
            r"'timing.corner_blend_s' must be in \(0, T/6\] = \(0, 0.5\]",
        ),
        ("[robot]\npayload_kg = true", r"'robot.payload_kg' must be a number"),
        ("[robot]\npreset = 'ur7'", r"'robot.preset' must be one of"),
        ("[base]\nxyz_m = [0.0, 0.0]", r"'base.xyz_m' must be a list of 3 numbers"),
        ("[base]\nxyz_m = [0.0, 0.0, 9.0]", r"'base.xyz_m\[2\]' must be in \[-5, 5\] m"),
        ("[conveyor]\ndirection = 'up'", r"'conveyor.direction' must be one of"),
        ("not toml [", r"not valid TOML"),
    ],
)
def test_invalid_values_name_the_key_and_range(text, pattern):
    with pytest.raises(SceneError, match=pattern):
        load_scene(text)
    assert issubclass(SceneError, ValueError)


def test_dt_dividing_T_is_accepted():
    s = scene_from_dict({"timing": {"T_s": 1.5, "dt_s": 0.005, "lead_s": 0.5}})
    assert s.n_samples == 301 and s.n_intervals == 300


def test_scene_is_a_pytree_with_static_shapes():
    s = default_scene()
    leaves, treedef = jax.tree_util.tree_flatten(s)
    assert all(not isinstance(x, str) for x in leaves)
    # static fields live in the treedef: a jitted function of the scene sees concrete T, N
    f = jax.jit(lambda sc: jnp.zeros(sc.n_samples) + sc.x0 * sc.T)
    assert f(s).shape == (301,) and np.allclose(f(s), -0.45)
    assert isinstance(jax.tree_util.tree_unflatten(treedef, leaves), Scene)


def test_robot_for_places_the_nozzle_on_the_flange_axis():
    s = default_scene()
    robot = robot_for(s, dtype=jnp.float64)
    q = jnp.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.2])
    flange = kinematics.fk_frames(robot, q)[6]
    tool = kinematics.fk(robot, q)
    offset = np.asarray(s.nozzle_offset_m)
    assert np.allclose(offset[:2], 0.0) and offset[2] > 0
    expect = flange[:3, 3] + offset[2] * flange[:3, 2]
    assert np.allclose(tool[:3, 3], expect, atol=1e-12)
    assert np.allclose(tool[:3, :3], flange[:3, :3], atol=1e-12)
    assert float(robot.payload_mass) == 1.0
    assert float(robot_for(s, payload_kg=5.0).payload_mass) == 5.0
