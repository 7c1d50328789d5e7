"""The MJCF model, Menagerie style: every scene loads and steps cleanly, the folder is complete, masses add up."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from qbot_lab.errors import AssetError
from qbot_lab.paths import ASSETS, ROBOT_XML, SCENE_XML, asset_path
from qbot_lab.sim.scene import compose_platoon, load_spec, robot_geometry, robot_prefix

MODEL_FOLDERS = sorted(p.parent for p in (ASSETS / "mjcf").glob("*/scene.xml"))


def _scene_params() -> list:
    params = [
        pytest.param(lambda p=path: mujoco.MjModel.from_xml_path(str(p)), id=path.name)
        for path in sorted((ASSETS / "mjcf").rglob("*.xml"))
    ]
    return params + [pytest.param(lambda: compose_platoon(3, 1.0, 0.005), id="platoon")]


@pytest.mark.parametrize("make_model", _scene_params())
def test_every_scene_steps_one_second_without_warnings(make_model):
    model = make_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T if model.nu else (np.zeros(0), np.zeros(0))
    for _ in range(int(1.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


@pytest.mark.parametrize("folder", MODEL_FOLDERS, ids=lambda p: p.name)
def test_model_folder_is_complete(folder):
    for name in ("README.md", "LICENSE", "CHANGELOG.md", "scene.xml", f"{folder.name}.xml"):
        assert (folder / name).is_file(), f"{folder.name} lacks {name}"


def test_robot_uses_implicitfast_and_dc_motors():
    model = mujoco.MjModel.from_xml_path(str(asset_path(SCENE_XML)))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nu == 2
    for name in ("left_wheel", "right_wheel"):
        act = model.actuator(name)
        assert act.gaintype[0] == mujoco.mjtGain.mjGAIN_DCMOTOR
        assert act.biastype[0] == mujoco.mjtBias.mjBIAS_DCMOTOR
        assert act.gear[0] == pytest.approx(49.5833)
        assert act.ctrlrange.tolist() == [-14.8, 14.8]


def test_masses_and_inertias_add_up():
    model = mujoco.MjModel.from_xml_path(str(asset_path(SCENE_XML)))
    assert model.body_mass.sum() == pytest.approx(4.5), "QBot 2e total mass (datasheet)"
    assert model.body("base").subtreemass[0] == pytest.approx(4.5)
    kobuki = model.body("base").mass[0] + model.body("left_wheel").mass[0] + model.body("right_wheel").mass[0]
    assert kobuki == pytest.approx(2.35), "Kobuki base with wheels (Kobuki spec)"
    for body in range(1, model.nbody):
        inertia = model.body_inertia[body]
        assert model.body_mass[body] > 0 and np.all(inertia > 0), model.body(body).name
        assert inertia.max() <= inertia.sum() - inertia.max() + 1e-12, "triangle inequality"


def test_robot_rests_on_its_wheels_and_front_caster():
    model = mujoco.MjModel.from_xml_path(str(asset_path(SCENE_XML)))
    data = mujoco.MjData(model)
    for _ in range(400):
        mujoco.mj_step(model, data)
    normal = {}
    for i in range(data.ncon):
        force = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, force)
        geom = data.contact[i].geom
        name = model.geom(geom[0] if geom[1] == model.geom("floor").id else geom[1]).name
        normal[name] = normal.get(name, 0.0) + force[0]
    weight = model.body_mass.sum() * 9.81
    assert sum(normal.values()) == pytest.approx(weight, rel=1e-3)
    assert normal["left_tyre"] == pytest.approx(normal["right_tyre"], rel=1e-6)
    assert normal["left_tyre"] + normal["right_tyre"] > 0.9 * weight, normal
    assert "back_caster" not in normal


def test_motor_no_load_speed_and_current_limit():
    """At the 14.8 V supply the wheel's no-load speed is 0.7 m/s; the current limit is 3 A."""
    model = mujoco.MjModel.from_xml_path(str(asset_path(SCENE_XML)))
    k = model.actuator_gainprm[0, 1]  # dcmotor gainprm: (R, K, ...)
    gear = model.actuator_gear[0, 0]
    radius = robot_geometry(model).wheel_radius
    no_load = 14.8 / k / gear * radius
    assert no_load == pytest.approx(0.70, abs=0.005)
    assert model.actuator_forcerange[0, 1] / k == pytest.approx(3.0)


def test_platoon_is_composed_with_prefixes():
    model = compose_platoon(3, 1.0, 0.005)
    names = {model.actuator(i).name for i in range(model.nu)}
    assert names == {f"{robot_prefix(i)}{w}_wheel" for i in range(3) for w in ("left", "right")}
    xs = [model.body(f"{robot_prefix(i)}base").pos[0] for i in range(3)]
    assert xs == [2.0, 1.0, 0.0]
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_wheel_separation_is_quanser_value():
    geometry = robot_geometry(mujoco.MjModel.from_xml_path(str(asset_path(ROBOT_XML))))
    assert geometry.track == pytest.approx(0.235)
    assert geometry.wheel_radius == pytest.approx(0.035)


def test_missing_and_broken_mjcf_raise_one_clear_error(tmp_path):
    with pytest.raises(AssetError, match="missing MJCF file"):
        load_spec(tmp_path / "nope.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body name='base'></mujoco>")
    with pytest.raises(AssetError, match="cannot parse") as info:
        compose_platoon(3, 1.0, 0.005, broken)
    assert "\n" not in str(info.value)
    with pytest.raises(AssetError, match="missing model asset"):
        asset_path("mjcf/none.xml")
