"""The offline command line: results a user can use, and one-line errors on bad input."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from auv_reconfig.core.configuration import load_configuration_file, resolve_configuration
from auv_reconfig.core.designs import SWEEP_AXES
from auv_reconfig.core.vehicle import load_vehicle

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / "config/missions/tidal_turbine.yaml"
RSM = REPO / "config/vehicles/rsm.yaml"


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "auv_reconfig.app.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd or REPO, timeout=300,
                          env={**__import__("os").environ, "PYTHONPATH": str(REPO)})


def _assert_user_error(proc, *words):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_optimize_writes_a_loadable_configuration(tmp_path):
    out = tmp_path / "best.yaml"
    proc = _cli("optimize", "--mission", MISSION, "--task", "hub_hover", "--population", 8,
                "--generations", 2, "--seed", 1, "--quiet", "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert "optimised_hub_hover" in proc.stdout and "Pareto front" in proc.stdout
    vehicle = load_vehicle(RSM)
    config = load_configuration_file(out, vehicle)
    assert config.azimuth.shape == (4,)
    # What the simulator's and supervisor's initial_configuration parameter accepts.
    assert resolve_configuration(vehicle, str(out)).name == config.name
    assert resolve_configuration(vehicle, "vectored_hand").name == "vectored_hand"
    assert resolve_configuration(vehicle, "").name == vehicle.baseline
    with pytest.raises(ValueError, match="no configuration named"):
        resolve_configuration(vehicle, "nope")
    doc = yaml.safe_load(out.read_text())
    assert doc["vehicle"] == "rsm" and doc["task"] == "hub_hover"
    assert doc["fitness"]["rms"] > 0


def test_simulate_fixed_prints_every_task():
    proc = _cli("simulate", "--mission", MISSION, "--fixed")
    assert proc.returncode == 0, proc.stderr
    for name in ("transit", "survey", "hub_hover", "rsm_fixed", "vectored_hand"):
        assert name in proc.stdout


@pytest.mark.parametrize("args,words", [
    (("optimize", "--task", "nope"), ("no task 'nope'",)),
    (("optimize", "--task", "survey", "--population", "2"), ("--population", "2")),
    (("optimize", "--task", "survey", "--generations", "many"), ("--generations", "many")),
    (("optimize", "--task", "survey", "--deadline", "-3"), ("--deadline",)),
    (("optimize", "--task", "survey", "--mission", "/nonexistent/m.yaml"),
     ("/nonexistent/m.yaml", "cannot be read")),
    (("simulate", "--fixed", "--reconfigure"), ("not allowed",)),
    (("frobnicate",), ("unknown command",)),
])
def test_bad_input_is_one_line_and_exit_2(args, words):
    _assert_user_error(_cli(*args), *words)


def test_bounds_min_above_max_is_reported(tmp_path):
    doc = yaml.safe_load(RSM.read_text())
    doc["search"]["kp"] = [3.0, 0.5]
    vehicle = tmp_path / "v.yaml"
    vehicle.write_text(yaml.safe_dump(doc))
    _assert_user_error(_cli("optimize", "--task", "survey", "--vehicle", vehicle),
                       "search.kp", "min must not exceed max", str(vehicle))


def test_configuration_for_another_vehicle_is_refused(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"name": "x", "vehicle": "bluerov2_heavy",
                                    "azimuth_deg": [0] * 4, "elevation_deg": [0] * 4,
                                    "kp": [1] * 6, "kd": [1] * 6,
                                    "tracking_point": [0, 0, 0]}))
    with pytest.raises(ValueError, match="vehicle"):
        load_configuration_file(path, load_vehicle(RSM))


@pytest.mark.slow
def test_results_study_writes_the_report_and_the_json(tmp_path):
    """The study at a tiny budget: every design and search, both files, the JSON's fields."""
    import json

    proc = _cli("results", "--seeds", 1, "--compare-seeds", 2, "--population", 8,
                "--generations", 2, "--ensemble", 2, "--draws", 2, "--stress-draws", 8,
                "--output-dir", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = (tmp_path / "reconfiguration.md").read_text()
    for name in ("transit", "survey", "hub_hover", "GA", "random", "CMA-ES", "DE",
                 "best static configuration", "Mann-Whitney", "In plain words",
                 "Per-task reconfiguration against the best static design",
                 "static angles, per-task gains (held)", "static angles, per-task gains (joint)",
                 "Reorientation or gain scheduling?", "stress p95 rms cm",
                 "Where the configurations stop holding", "What widening the design block costs"):
        assert name in text, name
    res = json.loads((tmp_path / "reconfiguration.json").read_text())
    for task in ("transit", "survey", "hub_hover"):
        designs = res["designs"][task]
        assert set(designs) >= {"rsm_fixed", "fixed_angles_tuned", "vectored_hand",
                                "static_mission", "static_held", "static_joint",
                                "reconfigured_nominal", "reconfigured_robust",
                                "reconfigured_wide"}
        for row in designs.values():
            assert {"nominal_rms", "test_mean_rms", "test_worst_rms", "nominal_energy",
                    "objective", "lost_control", "stress_mean_rms", "stress_p95_rms",
                    "stress_worst_rms", "stress_lost"} <= set(row)
            assert row["test_worst_rms"] >= row["test_mean_rms"] > 0
            assert row["stress_plants"] == 8
        assert set(res["comparison"][task]["values"]) == {"GA", "CMA-ES", "DE", "random"}
    assert set(res["mission_energy"]) >= {"static_mission", "static_held", "static_joint",
                                          "reconfigured_robust"}
    shares = res["shares"]["nominal"]
    for key in ("static_held", "static_joint"):
        assert len(shares[key]["seeds"]) == 1 and {"best", "mean", "std"} <= set(shares[key])
    for key, b in res["breaks"].items():
        assert set(b) == {"nominal_lost", "axes"}, key
        assert set(b["axes"]) == set(SWEEP_AXES), key
        assert set(b["nominal_lost"]) <= {"transit", "survey", "hub_hover"}, key
    assert "reconfigured_robust" in res["breaks"]
    again = tmp_path / "again"
    proc = _cli("results", "--render", tmp_path / "reconfiguration.json", "--output-dir", again)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (again / "reconfiguration.md").read_text() == text
    png = (tmp_path / "convergence.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
