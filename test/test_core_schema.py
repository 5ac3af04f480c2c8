"""Fast-tier tests: a bad vehicle or mission file fails naming the file, field and value.

What is tested and why
----------------------
Each test writes a copy of a shipped YAML file into ``tmp_path`` with one
defect and checks that loading it raises ``schema.ConfigError`` whose message
names the file, the dotted field and (where there is one) the offending value,
and whose ``field`` and ``value`` attributes say the same. The unmodified copy
must load (``test_unmodified_copies_load``), so each failure is caused by the
one defect. Defects: missing field, wrong type, negative mass, an angle outside
its thruster's bounds, min > max bounds, unknown task kind, a misspelt field,
an unreadable file, a non-mapping top level, invalid YAML, and a mission whose
second task starts far from where the first ends.

No ROS is imported.
"""

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.schema import ConfigError
from auv_reconfig.core.vehicle import load_vehicle

REPO_ROOT = Path(__file__).resolve().parent.parent
RSM = REPO_ROOT / "config" / "vehicles" / "rsm.yaml"
HEAVY = REPO_ROOT / "config" / "vehicles" / "bluerov2_heavy.yaml"
MISSION = REPO_ROOT / "config" / "missions" / "tidal_turbine.yaml"


def _read(path):
    return yaml.safe_load(Path(path).read_text(encoding="utf-8"))


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _vehicle_copy(tmp_path, edit, source=RSM):
    """Path of a copy of ``source`` after ``edit(data)``."""
    data = copy.deepcopy(_read(source))
    edit(data)
    return _write(tmp_path, "vehicle.yaml", data)


def _mission_copy(tmp_path, edit):
    """Path of a copy of the mission after ``edit(data)``, its vehicle an absolute path."""
    data = copy.deepcopy(_read(MISSION))
    data["vehicle"] = str(RSM)
    edit(data)
    return _write(tmp_path, "mission.yaml", data)


def _error(loader, path):
    with pytest.raises(ConfigError) as info:
        loader(path)
    return info.value


def _check(error, path, field, value=None, has_value=True):
    """The message starts with the file, names the field, and quotes the value."""
    message = str(error)
    assert message.startswith(f"{path}: {field}: "), message
    assert error.source == str(path)
    assert error.field == field
    if has_value:
        assert error.value == value
        assert message.endswith(f", got {value!r}"), message


def test_unmodified_copies_load(tmp_path):
    """The round-tripped copies are valid: every failure below is the one edit's doing."""
    assert load_vehicle(_vehicle_copy(tmp_path, lambda d: None)).name == "rsm"
    assert load_vehicle(_vehicle_copy(tmp_path, lambda d: None, HEAVY)).thrusters.n == 8
    assert len(load_mission(_mission_copy(tmp_path, lambda d: None)).tasks) == 3


def test_missing_field(tmp_path):
    """No ``mass``: 'mass: is required' (nothing to quote)."""
    path = _vehicle_copy(tmp_path, lambda d: d.pop("mass"))
    error = _error(load_vehicle, path)
    _check(error, path, "mass", has_value=False)
    assert "required" in str(error)


def test_wrong_type(tmp_path):
    """``mass: heavy`` is not a number; booleans are not numbers either."""
    path = _vehicle_copy(tmp_path, lambda d: d.update(mass="heavy"))
    _check(_error(load_vehicle, path), path, "mass", "heavy")
    path = _vehicle_copy(tmp_path, lambda d: d.update(mass=True))
    _check(_error(load_vehicle, path), path, "mass", True)


def test_negative_mass(tmp_path):
    """``mass: -3.0`` is below the plausible range (>= 0.1 kg)."""
    path = _vehicle_copy(tmp_path, lambda d: d.update(mass=-3.0))
    error = _error(load_vehicle, path)
    _check(error, path, "mass", -3.0)
    assert ">= 0.1" in str(error)


def test_wrong_length_vector(tmp_path):
    """A thruster position with two coordinates names the thruster by index."""
    path = _vehicle_copy(tmp_path, lambda d: d["thrusters"][2].update(position=[0.5, 0.0]))
    _check(_error(load_vehicle, path), path, "thrusters[2].position", [0.5, 0.0])


def test_configuration_angle_outside_thruster_bounds(tmp_path):
    """An azimuth of 45° where the Heavy's t4 is fixed at −45° names the entry and thruster."""
    def edit(data):
        data["configurations"]["heavy"]["azimuth_deg"][3] = 45.0

    path = _vehicle_copy(tmp_path, edit, HEAVY)
    error = _error(load_vehicle, path)
    _check(error, path, "configurations.heavy.azimuth_deg[3]", 45.0)
    assert "t4" in str(error) and "[-45, -45]" in str(error)


def test_configuration_angle_is_quoted_as_written(tmp_path):
    """RSM ``rsm_fixed`` azimuth 120° (bounds ±90°): quoted as 120.0, not a radian round trip."""
    def edit(data):
        data["configurations"]["rsm_fixed"]["azimuth_deg"][1] = 120

    path = _vehicle_copy(tmp_path, edit)
    error = _error(load_vehicle, path)
    _check(error, path, "configurations.rsm_fixed.azimuth_deg[1]", 120.0)
    assert "stern_starboard" in str(error) and "[-90, 90]" in str(error)


def test_configuration_angle_on_its_bound_is_accepted(tmp_path):
    """An angle exactly on a bound (here −90°, 90°) loads: the check is inclusive."""
    def edit(data):
        data["configurations"]["rsm_fixed"]["azimuth_deg"] = [-90, 90, 0, 0]
        data["configurations"]["rsm_fixed"]["elevation_deg"] = [0, 0, 90, -90]

    vehicle = load_vehicle(_vehicle_copy(tmp_path, edit))
    assert vehicle.configuration("rsm_fixed").azimuth[0] == pytest.approx(-np.pi / 2)


def test_thruster_bounds_min_above_max(tmp_path):
    """``azimuth_deg: [90, -90]`` on a thruster, and ``kp: [3, 0.05]`` in the search block."""
    path = _vehicle_copy(tmp_path, lambda d: d["thrusters"][1].update(azimuth_deg=[90, -90]))
    error = _error(load_vehicle, path)
    _check(error, path, "thrusters[1].azimuth_deg", [90.0, -90.0])
    assert "min must not exceed max" in str(error)
    path = _vehicle_copy(tmp_path, lambda d: d["search"].update(kp=[3.0, 0.05]))
    _check(_error(load_vehicle, path), path, "search.kp", [3.0, 0.05])


def test_misspelt_field(tmp_path):
    """``mas`` for ``mass`` is refused by name (not silently ignored), at any depth."""
    path = _vehicle_copy(tmp_path, lambda d: d.update(mas=d.pop("mass")))
    error = _error(load_vehicle, path)
    _check(error, path, "mas", has_value=False)
    assert "not a known field" in str(error) and "mass" in str(error)
    path = _vehicle_copy(tmp_path, lambda d: d["thruster_model"].update(max_forwrd=40.0))
    _check(_error(load_vehicle, path), path, "thruster_model.max_forwrd", has_value=False)


def test_unreadable_file(tmp_path):
    """A missing file fails as 'file: cannot be read', a directory as not a regular file."""
    for path, why in ((tmp_path / "absent.yaml", "cannot be read"),
                      (tmp_path, "is a directory, not a regular file")):
        error = _error(load_vehicle, path)
        _check(error, path, "file", has_value=False)
        assert why in str(error)


@pytest.mark.parametrize(("text", "kind"), [("- a\n- b\n", "list"), ("42\n", "int"),
                                             ("", "NoneType")])
def test_top_level_not_a_mapping(tmp_path, text, kind):
    """A list, a scalar or an empty file is refused with its type named."""
    path = tmp_path / "vehicle.yaml"
    path.write_text(text, encoding="utf-8")
    _check(_error(load_vehicle, path), path, "file", kind)


def test_invalid_yaml_names_the_line(tmp_path):
    """A YAML syntax error names the file and the line."""
    path = tmp_path / "vehicle.yaml"
    path.write_text("name: rsm\nmass: [1,\n", encoding="utf-8")
    error = _error(load_vehicle, path)
    _check(error, path, "file", has_value=False)
    assert "line" in str(error)


def test_unknown_task_kind(tmp_path):
    """``kind: hover`` lists the known kinds and quotes the value."""
    path = _mission_copy(tmp_path, lambda d: d["tasks"][0].update(kind="hover"))
    error = _error(load_mission, path)
    _check(error, path, "tasks[0].kind", "hover")
    assert "transit" in str(error) and "station_keeping" in str(error)


def test_misspelt_task_field(tmp_path):
    """``spead`` in a task is refused by its dotted name."""
    path = _mission_copy(tmp_path, lambda d: d["tasks"][0].update(spead=0.3))
    _check(_error(load_mission, path), path, "tasks[0].spead", has_value=False)


def test_missing_transit_speed(tmp_path):
    """A transit without ``speed``: 'tasks[0].speed: is required'; station keeping defaults."""
    path = _mission_copy(tmp_path, lambda d: d["tasks"][0].pop("speed"))
    error = _error(load_mission, path)
    _check(error, path, "tasks[0].speed", has_value=False)
    assert str(error) == f"{path}: tasks[0].speed: is required"
    path = _mission_copy(tmp_path, lambda d: d["tasks"][2].pop("speed"))
    assert load_mission(path).task("hub_hover").speed == pytest.approx(0.3)


def test_second_task_starts_far_from_the_first_end(tmp_path):
    """A survey centred 10 m further on starts 10 m from the transit's goal: refused."""
    path = _mission_copy(tmp_path, lambda d: d["tasks"][1].update(center=[60.0, 0.0, 12.0]))
    error = _error(load_mission, path)
    _check(error, path, "tasks[1]", "survey")
    assert "10.00 m" in str(error) and "'transit'" in str(error)


def test_second_task_starts_with_a_heading_jump(tmp_path):
    """Same place, but a survey whose start heading is 180° off the transit's: refused."""
    def edit(data):
        # Survey start point (44, 0, 12) = transit goal, reached from the other side:
        # centre at 38 m, start angle 0, so the heading toward the centre is 180°.
        data["tasks"][1].update(center=[38.0, 0.0, 12.0], start_angle_deg=0.0)

    path = _mission_copy(tmp_path, edit)
    error = _error(load_mission, path)
    _check(error, path, "tasks[1]", "survey")
    assert "heading" in str(error)


def test_mission_with_unreadable_vehicle(tmp_path):
    """A mission pointing at a missing vehicle file names that file."""
    path = _mission_copy(tmp_path, lambda d: d.update(vehicle=str(tmp_path / "nope.yaml")))
    error = _error(load_mission, path)
    _check(error, tmp_path / "nope.yaml", "file", has_value=False)
