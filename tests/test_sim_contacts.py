"""The simulator's contact reports: RoverPhysics's contact episodes in process on a world with
hand-placed rocks (the body into a tall rock, a wheel over a pebble, nothing on flat ground), and
the Sim plugin's `collisions` output as a real process on the bus."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from sojourn.plugins.mars_world import build_meshes, load_world
from sojourn.plugins.sim import Sim, make_physics
from sojourn.plugins.sim.contacts import BODY, WHEEL, Collision

# A flat ground with a tall rock (0.6 m high before burying a fifth of it, 1 m wide) 1.5 m ahead of
# the origin, and a pebble (8 cm showing) on the left wheels' track of a rover starting at y = 2.
ROCKS = """
seed: 1
ground: {size: [40, 40], relief_m: 0.0, fine_cell_m: 1.0, coarse_cell_m: 10.0}
rock_field:
  rocks: []
  ring: {count: 0}
  overhangs: {count: 0}
  bury: 0.2
  placed:
    - {name: tall_rock, center: [1.5, 0.0], width_m: 1.0, height_m: 0.6, roughness: 0}
    - {name: pebble, center: [1.0, 2.18], width_m: 0.3, height_m: 0.1, roughness: 0}
clear: []
"""


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOJOURN_CACHE", str(tmp_path_factory.getbasetemp() / "sojourn-cache"))


@pytest.fixture
def world(tmp_path):
    path = tmp_path / "rocks.yaml"
    path.write_text(textwrap.dedent(ROCKS).lstrip())
    return path


def drive(physics, seconds: float, wheel_velocity: float = 3.0):
    physics.run(0.3)                               # dropped 2 mm onto the ground: settle first
    physics.command(np.full(6, wheel_velocity), np.zeros(4))
    physics.run(seconds)


def test_the_obstacles_are_named_as_the_world_s_meshes(world):
    physics = make_physics(Sim.Params(world=str(world)))
    physics.run(0.01)
    # Verified, not assumed: the terrain URDF's collision shapes come in the order of the meshes.
    assert physics.obstacle_names() == [m.name for m in build_meshes(load_world(world))] == \
        ["ground", "tall_rock", "pebble"]


def test_driving_into_a_tall_rock_is_a_body_contact_naming_the_rock(world):
    physics = make_physics(Sim.Params(world=str(world)))
    drive(physics, 6.0)                             # 0.195 m/s: reaches the rock's face (1 m) at ≈ 4 s
    x = physics.ground_truth().position[0]
    assert 0.6 < x < 1.0                            # stopped at the rock
    body = [e for e in physics.contact_episodes if e.kind == BODY]
    assert body and {e.obstacle for e in body} == {"tall_rock"}
    assert {e.link for e in body} <= {"sensor_mount", "base_link", "solar_panel"}
    hit = body[0]
    assert 3.0 < hit.start_s < 5.0 and hit.impulse > 1.0 and hit.steps > 100
    assert hit.normal[0] < -0.9                     # from the rock into the rover: pushing it back
    assert 0.9 < hit.position[0] < 1.1              # on the rock's face (its centre 1.5 m, radius 0.5 m)
    assert ("sensor_mount", "tall_rock") in physics.contacts or ("base_link", "tall_rock") in physics.contacts


def test_driving_on_flat_ground_gives_no_contacts_and_a_wheel_over_a_pebble_a_wheel_contact(world):
    physics = make_physics(Sim.Params(world=str(world), start_y=2.0))
    drive(physics, 5.0)                             # ≈ 1 m: the left wheels roll over the pebble at x = 1
    assert physics.ground_truth().position[0] > 0.8
    assert physics.contact_episodes and all(e.kind == WHEEL for e in physics.contact_episodes)
    assert {e.obstacle for e in physics.contact_episodes} == {"pebble"}
    assert {e.link for e in physics.contact_episodes} <= {"wheel_link_front_left", "wheel_link_middle_left",
                                                          "wheel_link_rear_left"}
    # The wheels on the ground only: the world's ground mesh clear of the rocks, and the flat ground box.
    for flat in (make_physics(Sim.Params(world=str(world), start_y=-3.0)), make_physics(Sim.Params())):
        drive(flat, 3.0)
        assert flat.ground_truth().position[0] > 0.5
        assert not flat.contact_episodes and not flat.contacts


def test_the_body_on_the_ground_is_a_body_contact():
    physics = make_physics(Sim.Params())
    physics.reset_pose(0.0, 0.0, 0.0, z=0.2)
    physics.rover.getRootJoint().setPosition(0, 1.8)   # rolled onto its side: panel and body down
    physics.run(2.0)
    assert any(e.kind == BODY and e.obstacle == "ground" for e in physics.contact_episodes)


SIM_LAUNCH = """
sigint_timeout_s: 5
plugins:
  - name: sim
    plugin: sojourn.plugins.sim:Sim
    params: {{real_time_factor: 4.0, world: {world}, collision_period_s: 0.5}}
"""


def test_the_sim_plugin_publishes_a_collision_when_driven_into_a_rock(tmp_path, namespace, port, world,
                                                                     monkeypatch):
    import threading
    import time

    import conftest
    from conftest import Collector, launched, wait_for

    from sojourn.core import codec
    from sojourn.plugins.sojourner import DriveCommand

    monkeypatch.setitem(conftest.ENV, "SOJOURN_CACHE", str(tmp_path / "cache"))   # the launcher's
    with launched(tmp_path, namespace, port, SIM_LAUNCH.format(world=world), "sim") as run:
        session = run.session
        collisions = Collector(session, f"{namespace}/collisions", Collision)
        pub = session.declare_publisher(f"{namespace}/drive")
        stop = threading.Event()

        def drive_on():
            while not stop.is_set():
                pub.put(codec.encode(DriveCommand(wheel_velocity=np.full(6, 3.0), steering_angle=np.zeros(4))))
                time.sleep(0.05)
        threading.Thread(target=drive_on, daemon=True).start()
        try:
            # ≈ 4 s of sim time to the rock, then reports every 0.5 s while pushing against it.
            wait_for(lambda: len(collisions) >= 3, timeout=30, what="three collision reports")
        finally:
            stop.set()
        items = list(collisions.items)
    first = items[0]
    assert first.kind == "body" and first.obstacle == "tall_rock" and first.first and first.duration == 0.0
    assert first.header.frame_id == "world" and 3e9 < first.header.stamp < 6e9
    same = [m for m in items if (m.link, m.obstacle) == (first.link, first.obstacle)]
    assert [m.first for m in same] == [True] + [False] * (len(same) - 1)
    gaps = np.diff([m.header.stamp for m in same]) / 1e9
    assert np.all(gaps >= 0.5 - 1e-6) and np.all(gaps < 0.6)
    assert same[-1].impulse > same[0].impulse and same[-1].duration > 0.4
    assert "collision: " in run.out and "hit tall_rock" in run.out
    assert "Traceback" not in run.out, run.out
