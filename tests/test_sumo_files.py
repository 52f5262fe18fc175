"""A user's own SUMO files as scenarios: configurations, networks, route repairs, validation
(`epgsim.sumo_files`, `epgsim.sumo_routes`, `epgsim.scenario_sumo`)."""

import shutil
from pathlib import Path

import pytest
import yaml

from epgsim.scenario import ScenarioError, load_scenario
from epgsim.sumo_files import summarise_network
from epgsim.sumo_routes import read_route_files

ROOT = Path(__file__).resolve().parent.parent
#: CI has ../shared beside the checkout at the same relative path
US101 = ROOT.parent / "shared" / "data" / "sumo_us101_scenes"
A9 = ROOT.parent / "shared" / "data" / "sumo_highway_scenes"
needs_scenes = pytest.mark.skipif(not US101.is_dir() or not A9.is_dir(), reason="the shared SUMO scenes are not present")


def _copy(scene: str, tmp_path: Path) -> Path:
    src = (US101 if scene.startswith("USA") else A9) / scene
    dst = tmp_path / scene
    shutil.copytree(src, dst)
    return dst / f"{scene}.sumo.cfg"


@needs_scenes
def test_a_configuration_becomes_a_scenario_with_its_settings_honoured_or_named(tmp_path):
    cfg = _copy("USA_US101-10_1_I-1-1", tmp_path)
    before = sorted(p.name for p in cfg.parent.iterdir())
    s = load_scenario(cfg)
    assert (s.name, s.backend, s.road.type, s.road.route, s.road.lanes) == ("USA_US101-10_1_I-1-1", "sumo", "sumo_net",
                                                                           ["8", "30"], 5)
    assert s.road.length_m == pytest.approx(184.123, abs=1e-3)
    assert s.road.lane_width_m == pytest.approx(3.284, abs=1e-3)
    assert s.traffic.behaviour.lane_change_duration_s == 15.0 and s.traffic.teleport_after_s == -1.0
    assert s.traffic.source == "files" and s.traffic.warmup_s == 0.0
    assert s.ego.take_over == "524"  # of the vehicles departing at 0.1 s, the one nearest x = 92 m
    notes = "\n".join(s.notes)
    for text in ("lanechange.duration 15 honoured", "time-to-teleport -1 honoured", "step-length 0.1 replaced",
                 "lanechange-output not written", "2 vehicles: repeated edge kept once",
                 "1 vehicle: cut before a gap without a path", "takes over vehicle '524'", "duration_s: 8.2 s"):
        assert text in notes, text
    assert s.duration_s == 8.2
    assert sorted(p.name for p in cfg.parent.iterdir()) == before  # nothing written beside the user's files


@needs_scenes
def test_the_main_route_of_a_split_carriageway_has_the_most_lane_metres():
    net = A9 / "DEU_A9-1_1_I-1-1" / "DEU_A9-1_1_I-1-1.net.xml"
    s = summarise_network(net)
    assert s.route == ("48957", "48963", "48975", "48987")
    assert (s.lanes, s.entry_edges) == (4, ("48957", "48959"))
    # one world frame across the split into parallel edges: every lane where its lane number says
    from epgsim.sumo_files import read_net

    net, w = read_net(net), s.lane_width_m
    for lane, from_right in (("48967_0", 0), ("48967_1", 1), ("48963_0", 2), ("48963_1", 3), ("48969_0", -1),
                             ("48987_0", 0), ("48987_1", 1), ("48983_0", 2), ("48981_0", 3)):
        shape = net.getLane(lane).getShape()
        y = s.frame.to_world([shape[len(shape) // 2]])[0, 1]
        assert abs(y - (from_right + 0.5) * w) < 0.45 * w, (lane, y)


def _routes(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "r.rou.xml"
    p.write_text(f"<routes>{body}</routes>")
    return p


@needs_scenes
def test_routes_that_sumo_would_refuse_are_repaired_and_counted(tmp_path):
    net = US101 / "USA_US101-10_1_I-1-1" / "USA_US101-10_1_I-1-1.net.xml"
    body = ('<vehicle id="a" depart="0.1" departLane="1" departPos="5" departSpeed="10"><route edges="8 8 30"/></vehicle>'
            '<vehicle id="b" depart="0.1"><route edges="8 4 30"/></vehicle>'
            '<vehicle id="c" depart="1"><route edges="8 nowhere"/></vehicle>'
            '<route id="R" edges="8 30"/><vehicle id="d" depart="2" route="R"/>'
            '<person id="p" depart="0"><walk edges="8"/></person>')
    files = read_route_files([_routes(tmp_path, body)], net)
    assert [(v.id, v.edges) for v in files.vehicles] == [("a", ("8", "30")), ("b", ("8",)), ("d", ("8", "30"))]
    assert files.vehicles[0].depart_lane == 1 and files.vehicles[1].depart_lane is None
    assert files.notes == ("1 vehicle: cut before a gap without a path", "1 vehicle: dropped: an edge the network lacks",
                           "1 person dropped (epgsim simulates vehicles)", "1 vehicle: repeated edge kept once")
    out = files.write(tmp_path / "out.rou.xml", without="a")
    assert 'id="a"' not in out.read_text() and 'id="d"' in out.read_text()


def _net_scenario(tmp_path: Path, **changes) -> Path:
    data = {"name": "mine", "backend": "sumo", "duration_s": 10,
            "road": {"type": "sumo_net", "net_file": str(US101 / "USA_US101-10_1_I-1-1" / "USA_US101-10_1_I-1-1.net.xml")},
            "traffic": {"warmup_s": 5}, "ego": {"lane": 2, "start_x_m": 50}}
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            data.setdefault(section, {})[field] = value
        else:
            data[section] = value
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@needs_scenes
@pytest.mark.parametrize("changes,expected", [
    ({"road__net_file": "missing.net.xml"}, "road.net_file: no such file"),
    ({"backend": "highway_env"}, "backend: road.type 'sumo_net' (a SUMO network) runs on backend 'sumo'"),
    ({"road__lanes": 3}, "road.lanes: taken from the network with road.type 'sumo_net' (5); leave it unset"),
    ({"road__route": ["8", "4"]}, "road.route: no connection from edge '8' to '4'"),
    ({"ego__take_over": "500"}, "ego.take_over: needs route files"),
    ({"ego__start_x_m": 180}, "ego.start_x_m: must lie on the road's route"),
    ({"ego__speed_mps": 40.0}, "ego.speed_mps: 40 m/s is above the road's speed limit"),
    ({"traffic__source": "files"}, "traffic.source: 'files' needs road.route_files"),
    ({"road__ramp": {"merge_x_m": 100}}, "road.ramp: not used with road.type 'sumo_net'"),
])
def test_a_sumo_net_scenario_that_cannot_work_is_one_error_naming_its_field(tmp_path, changes, expected):
    with pytest.raises(ScenarioError) as e:
        load_scenario(_net_scenario(tmp_path, **changes))
    assert any(expected in line for line in e.value.errors), e.value.errors


@needs_scenes
def test_take_over_names_a_vehicle_of_the_route_files(tmp_path):
    scene = US101 / "USA_US101-10_1_I-1-1"
    p = _net_scenario(tmp_path, road__route_files=[str(scene / "USA_US101-10_1_I-1-1.vehicles.rou.xml")],
                      road__additional_files=[str(scene / "USA_US101-10_1_I-1-1.add.xml")],
                      ego={"take_over": "nobody"})
    with pytest.raises(ScenarioError, match=r"ego.take_over: no vehicle 'nobody' in the route files \(they have '500'"):
        load_scenario(p)
    s = load_scenario(_net_scenario(tmp_path, road__route_files=[str(scene / "USA_US101-10_1_I-1-1.vehicles.rou.xml")],
                                    ego={"take_over": "501"}))
    assert s.ego.take_over == "501" and s.traffic.source == "files"


def test_sumo_files_only_on_a_sumo_net_road(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"name": "x", "backend": "sumo", "road": {"net_file": "a.net.xml"},
                                 "ego": {"take_over": "v"}}))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert "road.net_file: only with road.type 'sumo_net'" in e.value.errors
    assert "ego.take_over: only with road.type 'sumo_net'" in e.value.errors


@needs_scenes
def test_content_hash_counts_the_network_by_content_not_path(tmp_path):
    a = load_scenario(_net_scenario(tmp_path))
    moved = tmp_path / "elsewhere.net.xml"
    shutil.copy(US101 / "USA_US101-10_1_I-1-1" / "USA_US101-10_1_I-1-1.net.xml", moved)
    b = load_scenario(_net_scenario(tmp_path, road__net_file=str(moved)))
    assert a.road.net_file != b.road.net_file and a.content_hash() == b.content_hash()
