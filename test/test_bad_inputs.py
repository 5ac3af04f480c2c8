"""The bad-input table: whatever a user gives the command line, refused in one line.

What is tested and why
----------------------
Each row is one input a hostile-but-fair user might give ``auv-reconfig``: a
vehicle or mission file with one defect (out of range, not finite, the wrong
type, missing, a key written twice, random bytes, not UTF-8), a bad option of
``optimize``, ``simulate``, ``mission``, ``report``, ``results``, ``faults``,
``study`` or ``bag``, a bad ``--perturb`` or ``--fault`` spec, a bag that is not one. The
command must exit with status 2 and write exactly one line on stderr (no
traceback, no usage block) that names the file and/or the field and the value.

Every refusal comes before any heavy work: no row runs a rollout, so the whole
table runs in seconds (rows run through the in-process ``main``; those marked
``proc`` as a real ``python -m auv_reconfig.app.cli`` process, as the
``auv-reconfig`` script runs it). The second table holds what must be
accepted: numbers written as people write them (``1.0e12``, ``1e-3``, ``1e3``
for an integer), and bags cut short, which are read up to their last complete
chunk with a warning that says so.

The ROS-side rows (node parameters, Reconfigure requests, the replay node) are
in ``test_bad_inputs_ros.py``.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.serialization import serialize_message

from auv_reconfig.app import cli
from auv_reconfig.core.mission import load_mission
from auv_reconfig.core.vehicle import load_vehicle
from auv_reconfig.recording import BagWriter

REPO = Path(__file__).resolve().parent.parent
RSM = REPO / "config" / "vehicles" / "rsm.yaml"
MISSION = REPO / "config" / "missions" / "tidal_turbine.yaml"
STUDY = REPO / "config" / "studies" / "ci_small.yaml"

# Vehicle files: rsm.yaml with one edit (old text -> new text, old found exactly once).
VEHICLES = {
    "mass_1e300": ("mass: 60.0 ", "mass: 1e300 "),
    "mass_1.0e12": ("mass: 60.0 ", "mass: 1.0e12 "),
    "mass_nan": ("mass: 60.0 ", "mass: .nan "),
    "mass_text": ("mass: 60.0 ", "mass: heavy "),
    "mass_missing": ("mass: 60.0 ", "# mass: 60.0 "),
    "mass_twice": ("mass: 60.0 ", "mass: 60.0\nmass: 61.0 "),
    "inertia_1e200": ("inertia: [1.2, 7.2, 7.5]", "inertia: [1e200, 7.2, 7.5]"),
    "added_mass_negative": ("added_mass: [6.0, 55.0,", "added_mass: [6.0, -55.0,"),
    "damping_inf": ("linear_damping: [5.0,", "linear_damping: [.inf,"),
    "rho_5000": ("rho: 1026.0 ", "rho: 5000 "),
    "max_forward_0": ("max_forward: 40.0 ", "max_forward: 0 "),
    "search_kp_1e3": ("kp: [0.05, 3.0] ", "kp: [0.05, 1e3] "),
    "search_ki_5000": ("kp: [0.05, 3.0]                 # 1/s^2\n  kd: [0.2, 5.0] ",
                       "kp: [0.05, 100]\n  kd: [0.2, 100] "),
    "tracking_point_50": ("tracking_point: [0.0, 0.0, 0.0]\n  vectored_hand:",
                          "tracking_point: [50.0, 0.0, 0.0]\n  vectored_hand:"),
    "exponents": ("mass: 60.0 ", "mass: 6.0e1 "),  # accepted: 60 kg as people write it
}
VEHICLES["exponents_more"] = ("time_constant: 0.2 ", "time_constant: 2e-1 ")

# Mission files: tidal_turbine.yaml (vehicle path made absolute) with one edit.
MISSIONS = {
    "goal_1e12": ("goal: [44.0, 0.0, 12.0]", "goal: [1e12, 0.0, 12.0]"),
    "goal_100km": ("start: [0.0, 0.0, 3.0]\n    goal: [44.0, 0.0, 12.0]",
                   "start: [-99956.0, 0.0, 3.0]\n    goal: [44.0, 0.0, 12.0]"),
    "kind_hover": ("kind: transit", "kind: hover"),
    "speed_negative": ("speed: 0.7", "speed: -0.7"),
    "current_5": ("current: [0.15, 0.1, 0.0]", "current: [5.0, 0.1, 0.0]"),
    "current_short": ("current: [0.15, 0.1, 0.0]", "current: [0.15, 0.1]"),
    "dt_0": ("    speed: 0.7\n", "    speed: 0.7\n    dt: 0\n"),
    "duration_1e6": ("duration: 45.0", "duration: 1e6"),
    "speed_twice": ("    speed: 0.7\n", "    speed: 0.7\n    speed: 0.8\n"),
    "deadline_1e9": ("deadline: 30.0 ", "deadline: 1e9 "),
    "population_2": ("flies\n  population: 64", "flies\n  population: 2"),
    "plan_population_2": ("  population: 64                  # the study's",
                          "  population: 2                  # the study's"),
    "plan_restarts_0": ("  restarts: 3 ", "  restarts: 0 "),
    "plan_unknown": ("  contingency_restarts: 1", "  contingency_restart: 1"),
    "tolerance_0": ("tolerance: 0.03 ", "tolerance: 0.0 "),
    "rotor_radius_text": ("rotor_radius: 4.0", "rotor_radius: four"),
    "hover_1h": ("duration: 45.0", "duration: 3600.0"),  # valid at 20 Hz, not at 1 kHz
    "exponents": ("speed: 0.7", "speed: 7e-1"),  # accepted
    "transit_zero": ("goal: [44.0, 0.0, 12.0]", "goal: [0.0, 0.0, 3.0]"),
}
MISSIONS["exponents_more"] = ("flies\n  population: 64", "flies\n  population: 6.4e1")


def _edited(text, old, new, what):
    assert text.count(old) == 1, f"{what}: {old!r} is not in the file exactly once"
    return text.replace(old, new)


def status_bag(path, n=200, cut=False):
    """A bag of ``n`` mission-status messages in small chunks; ``cut``: its first half only."""
    from auv_reconfig_interfaces.msg import MissionStatus

    with BagWriter(path, chunk_size=1024) as bag:
        bag.add_topic("/auv/mission_status", "auv_reconfig_interfaces/msg/MissionStatus")
        for k in range(n):
            st = MissionStatus(task_name="transit", task_index=0, state="running",
                               tracking_error=0.1)
            st.header.stamp.sec, st.header.stamp.nanosec = 100 + k // 10, (k % 10) * 10**8
            bag.write("/auv/mission_status", serialize_message(st),
                      1_700_000_000_000_000_000 + k * 10**8)
    if cut:
        mcap = next(Path(path).glob("*.mcap"))
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """{name: path} of every input of the tables, written once."""
    tmp = tmp_path_factory.mktemp("inputs")
    out = {"dir": tmp / "a_directory", "missing": tmp / "missing.yaml", "tmp": tmp,
           "short_plan": REPO / "config" / "plans" / "tidal_turbine_short.yaml"}
    out["dir"].mkdir()
    vehicle = RSM.read_text(encoding="utf-8")
    for name, (old, new) in VEHICLES.items():
        out[f"v_{name}"] = tmp / f"v_{name}.yaml"
        out[f"v_{name}"].write_text(_edited(vehicle, old, new, name), encoding="utf-8")
    mission = _edited(MISSION.read_text(encoding="utf-8"), "vehicle: ../vehicles/rsm.yaml",
                      f"vehicle: {RSM}", "mission")
    for name, (old, new) in MISSIONS.items():
        out[f"m_{name}"] = tmp / f"m_{name}.yaml"
        out[f"m_{name}"].write_text(_edited(mission, old, new, name), encoding="utf-8")
    study = _edited(STUDY.read_text(encoding="utf-8"),
                    "mission: ../missions/tidal_turbine_short.yaml",
                    f"mission: {MISSION.with_name('tidal_turbine_short.yaml')}", "study")
    out["s_ok"] = tmp / "s_ok.yaml"
    out["s_ok"].write_text(study, encoding="utf-8")
    out["s_twice"] = tmp / "s_twice.yaml"
    out["s_twice"].write_text(_edited(study, "current_speed: [0.1, 0.3]",
                                      "current_speed: [0.1, 0.1]", "study"), encoding="utf-8")
    out["random"] = tmp / "random.yaml"  # seeded: the same bytes every run
    out["random"].write_bytes(np.random.default_rng(12).bytes(4000))
    out["latin1"] = tmp / "latin1.yaml"
    out["latin1"].write_bytes(vehicle.encode().replace(b"# RSM", b"# \xe9 RSM", 1))
    out["empty"] = tmp / "empty.yaml"
    out["empty"].write_bytes(b"")
    out["empty_mcap"] = tmp / "empty.mcap"
    out["empty_mcap"].write_bytes(b"")
    out["half_bag"] = status_bag(tmp / "half_bag", cut=True)
    out["header_only"] = status_bag(tmp / "header_only", n=0)  # magic and header, no chunk
    mcap = out["header_only"] / "header_only_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[:data.index(b"auv_reconfig.recording") + 22])
    out["dir_full"] = tmp / "dir_full"
    out["dir_full"].mkdir()
    (out["dir_full"] / "keep.txt").write_text("a file of the user's\n")
    out["fifo"] = tmp / "fifo.yaml"  # opening it for reading would wait for a writer
    os.mkfifo(out["fifo"])
    out["fifo_mcap"] = tmp / "fifo.mcap"
    os.mkfifo(out["fifo_mcap"])
    out["bag_meta_fifo"] = tmp / "bag_meta_fifo"
    out["bag_meta_fifo"].mkdir()
    os.mkfifo(out["bag_meta_fifo"] / "metadata.yaml")
    out["big"] = tmp / "big.yaml"  # 4 MiB of comment and one byte more
    out["big"].write_bytes(b"#" * (4 * 2**20) + b"\n")
    rsm = yaml.safe_load(vehicle)
    for n in (0, 17, 1000):
        out[f"v_thrusters_{n}"] = tmp / f"v_thrusters_{n}.yaml"
        out[f"v_thrusters_{n}"].write_text(yaml.safe_dump({**rsm, "thrusters": [
            {**rsm["thrusters"][0], "name": f"t{i}"} for i in range(n)]}), encoding="utf-8")
    out["m_vehicle_zero"] = tmp / "m_vehicle_zero.yaml"
    out["m_vehicle_zero"].write_text(_edited(mission, f"vehicle: {RSM}", "vehicle: /dev/zero",
                                             "mission"), encoding="utf-8")
    return out


def _run(argv, capsys, proc=False):
    """(status, stdout, stderr) of ``auv-reconfig <argv>``, in-process or as a process."""
    if proc:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
        r = subprocess.run([sys.executable, "-m", "auv_reconfig.app.cli", *argv], cwd=REPO,
                           env=env, capture_output=True, text=True, timeout=300)
        return r.returncode, r.stdout, r.stderr
    status = cli.main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def row(argv, *words, proc=False, id=None):
    """One row: ``argv`` (``{name}`` = a path of ``files``) and what the line must contain."""
    return pytest.param(argv, words, proc, id=id or " ".join(argv)[:60])


OPT = ["optimize", "--task", "transit"]
REFUSED = [
    # -- vehicle files (the issue's: 1e300, 1e200, a key twice, random bytes) ------------
    row([*OPT, "--vehicle", "{v_mass_1e300}"], "{v_mass_1e300}: mass:", "<= 100000.0",
        "1e+300", id="vehicle mass 1e300", proc=True),
    row([*OPT, "--vehicle", "{v_mass_1.0e12}"], "{v_mass_1.0e12}: mass:", "<= 100000.0",
        "got 1000000000000.0", id="vehicle mass 1.0e12 (a number, out of range)"),
    row([*OPT, "--vehicle", "{v_inertia_1e200}"], "inertia[0]:", "1e+200",
        id="vehicle inertia 1e200"),
    row([*OPT, "--vehicle", "{v_mass_twice}"], "{v_mass_twice}: file:", "'mass'",
        "written twice", id="vehicle mass written twice"),
    row([*OPT, "--vehicle", "{random}"], "{random}: file:", "binary file",
        id="vehicle of random bytes", proc=True),
    row([*OPT, "--vehicle", "{latin1}"], "{latin1}: file:", "not UTF-8", "0xe9",
        id="vehicle not UTF-8"),
    row([*OPT, "--vehicle", "{empty}"], "{empty}: file:", "mapping", "NoneType",
        id="vehicle empty file"),
    row([*OPT, "--vehicle", "{v_mass_nan}"], "mass:", "finite", "nan", id="vehicle mass nan"),
    row([*OPT, "--vehicle", "{v_mass_text}"], "mass:", "must be a number", "'heavy'",
        id="vehicle mass text"),
    row([*OPT, "--vehicle", "{v_mass_missing}"], "{v_mass_missing}: mass:", "required",
        id="vehicle mass missing"),
    row([*OPT, "--vehicle", "{v_added_mass_negative}"], "added_mass[1]:", "-55.0",
        id="vehicle added mass negative"),
    row([*OPT, "--vehicle", "{v_damping_inf}"], "linear_damping[0]:", "finite", "inf",
        id="vehicle damping inf"),
    row([*OPT, "--vehicle", "{v_rho_5000}"], "rho:", "<= 1100.0", "5000",
        id="vehicle rho 5000"),
    row([*OPT, "--vehicle", "{v_max_forward_0}"], "thruster_model.max_forward:", "> 0.0",
        id="vehicle max thrust 0"),
    row([*OPT, "--vehicle", "{v_search_kp_1e3}"], "search.kp[1]:", "<= 100.0", "1000.0",
        id="vehicle search kp 1e3"),
    row([*OPT, "--vehicle", "{v_search_ki_5000}"], "search.ki_ratio:", "ki up to 5000",
        "1000", id="vehicle search allows ki above the controller's limit"),
    row([*OPT, "--vehicle", "{v_tracking_point_50}"],
        "configurations.rsm_fixed.tracking_point[0]:", "<= 10.0", "50.0",
        id="vehicle tracking point 50 m"),
    row([*OPT, "--vehicle", "{dir}"], "{dir}: file:", "is a directory, not a regular file",
        id="vehicle is a directory"),
    row([*OPT, "--vehicle", "{v_thrusters_1000}"], "{v_thrusters_1000}: thrusters:",
        "must list 1 to 16 thrusters, got 1000", id="vehicle of 1000 thrusters"),
    row([*OPT, "--vehicle", "{v_thrusters_17}"], "thrusters:", "1 to 16", "got 17",
        id="vehicle of 17 thrusters"),
    row([*OPT, "--vehicle", "{v_thrusters_0}"], "thrusters:", "1 to 16", "got 0",
        id="vehicle of no thruster"),
    # -- files that are not regular files or are too large (read before a byte) ----------
    row([*OPT, "--vehicle", "/dev/zero"], "/dev/zero: file:", "a character device",
        "not a regular file", id="vehicle /dev/zero (a file that never ends)", proc=True),
    row([*OPT, "--vehicle", "{fifo}"], "{fifo}: file:", "a FIFO", id="vehicle is a FIFO"),
    row([*OPT, "--vehicle", "{big}"], "{big}: file:", "4,194,305 bytes", "4 MiB",
        id="vehicle of more than 4 MiB"),
    row([*OPT, "--mission", "{m_vehicle_zero}"], "/dev/zero: file:", "a character device",
        id="mission whose vehicle is /dev/zero"),
    row(["mission", "--mission", "{m_vehicle_zero}", "--no-record"], "/dev/zero: file:",
        "a character device", id="mission whose vehicle is /dev/zero (bring-up)"),
    row(["simulate", "--mission", "{fifo}"], "{fifo}: file:", "a FIFO",
        id="simulate a mission that is a FIFO"),
    row(["study", "/dev/zero"], "/dev/zero: file:", "a character device",
        id="study /dev/zero"),
    row(["study", "{big}"], "{big}: file:", "4 MiB", id="study of more than 4 MiB"),
    row(["report", "/dev/zero"], "/dev/zero:", "a character device", id="report /dev/zero"),
    row(["report", "{fifo_mcap}"], "{fifo_mcap}:", "a FIFO", id="report a FIFO .mcap"),
    row(["report", "{bag_meta_fifo}"], "{bag_meta_fifo}/metadata.yaml:", "a FIFO",
        id="report a bag whose metadata.yaml is a FIFO"),
    row(["report", "{half_bag}", "--no-plots", "--out", "{tmp}/r4", "--mission", "/dev/zero"],
        "/dev/zero: file:", "a character device", id="report --mission /dev/zero"),
    row(["bag", "info", "/dev/zero"], "/dev/zero:", "a character device",
        id="bag info /dev/zero"),
    row(["bag", "repair", "{fifo_mcap}"], "{fifo_mcap}:", "a FIFO", id="bag repair a FIFO"),
    row([*OPT, "--vehicle", "{missing}"], "{missing}: file:", "cannot be read",
        id="vehicle missing"),
    # -- mission files (the issue's: a goal 1e12 m away, a 100 km transit) ---------------
    row(["optimize", "--task", "transit", "--mission", "{m_goal_1e12}"],
        "{m_goal_1e12}: tasks[0].goal[0]:", "1000000000000.0", id="mission goal 1e12 m",
        proc=True),
    row(["mission", "--mission", "{m_goal_1e12}", "--no-record"],
        "{m_goal_1e12}: tasks[0].goal[0]:", "1000000000000.0",
        id="mission goal 1e12 m (bring-up)"),
    row(["optimize", "--task", "transit", "--mission", "{m_goal_100km}"],
        "{m_goal_100km}: tasks[0].goal:", "control steps", "at most 1000000",
        id="mission 100 km transit over the step limit"),
    row(["simulate", "--fixed", "--mission", "{m_goal_100km}"], "tasks[0].goal:",
        "at most 1000000", id="mission 100 km transit (simulate)"),
    row(["mission", "--mission", "{m_hover_1h}", "--control-rate", "1000", "--no-record"],
        "control_rate_hz: 1000 Hz", "'hub_hover'", "3600000 control steps",
        "at most 1000000", id="mission 1 h hover at 1 kHz over the step limit"),
    row(["optimize", "--task", "transit", "--mission", "{m_transit_zero}"],
        "{m_transit_zero}: tasks[0].goal:", "is 0 m from the start", "a transit must move",
        id="mission zero-length transit (named, not the next task)"),
    row(["optimize", "--task", "transit", "--mission", "{m_kind_hover}"],
        "tasks[0].kind:", "'hover'", id="mission unknown task kind"),
    row(["optimize", "--task", "transit", "--mission", "{m_speed_negative}"],
        "tasks[0].speed:", "-0.7", id="mission negative speed"),
    row(["optimize", "--task", "transit", "--mission", "{m_current_5}"],
        "tasks[0].current[0]:", "<= 3.0", "5.0", id="mission current 5 m/s"),
    row(["optimize", "--task", "transit", "--mission", "{m_current_short}"],
        "tasks[0].current:", "list of 3", id="mission current of two numbers"),
    row(["optimize", "--task", "transit", "--mission", "{m_dt_0}"], "tasks[0].dt:",
        ">= 0.001", id="mission dt 0"),
    row(["optimize", "--task", "transit", "--mission", "{m_duration_1e6}"],
        "tasks[2].duration:", "<= 3600.0", "1000000.0", id="mission duration 1e6"),
    row(["optimize", "--task", "transit", "--mission", "{m_speed_twice}"],
        "{m_speed_twice}: file:", "'speed'", "written twice", id="mission key twice"),
    row(["optimize", "--task", "transit", "--mission", "{m_deadline_1e9}"],
        "{m_deadline_1e9}: optimizer.deadline:", "<= 86400.0", "1000000000.0",
        id="mission deadline 1e9 s (names the file)"),
    row(["optimize", "--task", "transit", "--mission", "{m_population_2}"],
        "optimizer.population:", ">= 4", "2", id="mission population 2"),
    row(["plan", "--check", "--mission", "{m_plan_population_2}"],
        "{m_plan_population_2}: plan.population:", ">= 4", "2",
        id="mission plan population 2"),
    row(["plan", "--check", "--mission", "{m_plan_restarts_0}"],
        "plan.restarts:", ">= 1", "0", id="mission plan restarts 0"),
    row(["plan", "--check", "--mission", "{m_plan_unknown}"],
        "plan:", "contingency_restart", id="mission plan unknown field"),
    row(["plan", "--check", "--mission", "{m_tolerance_0}"],
        "tolerance:", ">= 0.001", "0.0", id="mission tolerance 0"),
    row(["optimize", "--task", "transit", "--mission", "{m_rotor_radius_text}"],
        "turbine.rotor_radius:", "'four'", id="mission turbine radius text"),
    row(["optimize", "--task", "transit", "--mission", "{random}"], "{random}: file:",
        "binary file", id="mission of random bytes"),
    row(["optimize", "--task", "transit", "--mission", "{dir}"], "{dir}: file:",
        "is a directory", id="mission is a directory"),
    # -- options of optimize and simulate ---------------------------------------------------
    row([*OPT, "--population", "2"], "--population", "[4, 10000]", "2"),
    row([*OPT, "--population", "2.5"], "--population", "integer", "'2.5'"),
    row([*OPT, "--generations", "many"], "--generations", "'many'"),
    row([*OPT, "--deadline", "-3"], "--deadline", "-3"),
    row([*OPT, "--deadline", "inf"], "--deadline", "inf"),
    row([*OPT, "--deadline", "nan"], "--deadline", "nan"),
    row([*OPT, "--seed", "-1"], "--seed", "-1"),
    row(["optimize", "--task", "nope"], "no task 'nope'", "transit"),
    row([*OPT, "--start", "nope"], "configurations:", "'nope'", "rsm_fixed"),
    row([*OPT, "--output", "{dir}"], "--output", "{dir}", "directory",
        id="optimize --output a directory (before the search)"),
    row([*OPT, "--bogus"], "unrecognized arguments: --bogus"),
    row(["optimize"], "required", "--task"),
    row(["simulate", "--ensemble", "0"], "--ensemble", "0"),
    row(["simulate", "--fixed", "--reconfigure"], "not allowed"),
    # -- --perturb specs (core.uncertainty.parse_perturbation) ----------------------------
    row(["simulate", "--fixed", "--perturb", "added_mass=abc"], "--perturb:", "added_mass",
        "'abc'"),
    row(["simulate", "--fixed", "--perturb", "mass=5"], "--perturb:", "mass", "[0.5, 2.0]",
        "5.0"),
    row(["simulate", "--fixed", "--perturb", "seed=-1"], "--perturb:", "seed", "'-1'"),
    row(["simulate", "--fixed", "--perturb", "noise=-3"], "--perturb:", "noise", "'-3'"),
    row(["simulate", "--fixed", "--perturb", "bogus=1"], "--perturb:", "'bogus'"),
    row(["simulate", "--fixed", "--perturb", "current_error=1:2"], "--perturb:",
        "current_error", "'1:2'"),
    row(["simulate", "--fixed", "--perturb", "damping"], "--perturb:", "damping",
        "needs a value"),
    row(["simulate", "--fixed", "--perturb", "seed=1,mass=1.1"], "--perturb:", "alone"),
    row(["mission", "--perturb", "thrust=abc"], "--perturb:", "thrust", "'abc'"),
    # -- mission (the bring-up): one line, never a usage block ---------------------------
    row(["mission", "--bogus"], "unrecognized arguments: --bogus", proc=True),
    row(["mission", "--real-time-factor", "abc"], "--real-time-factor", "'abc'"),
    row(["mission", "--real-time-factor", "-1"], "--real-time-factor", "-1"),
    row(["mission", "--control-rate", "1e-3"], "--control-rate", "0.001"),
    row(["mission", "--tasks", "-1"], "--tasks", "-1"),
    row(["mission", "--namespace", "a b"], "--namespace", "'a b'"),
    row(["mission", "--optimizer-wait", "5000"], "--optimizer-wait", "[0, 3600]", "5000"),
    row(["mission", "--tasks", "99"], "task_count:", "has 3 tasks", "99",
        id="mission --tasks beyond the mission's tasks"),
    row(["mission", "--plan", "{missing}"], "{missing}", "no plan", "auv-reconfig plan",
        id="mission --plan that does not exist"),
    row(["mission", "--plan", "{short_plan}"], "{short_plan}", "another mission",
        id="mission --plan of another mission"),
    row(["mission", "--plan", "{random}"], "{random}: file:", "binary file",
        id="mission --plan of random bytes"),
    row(["mission", "--mission", "{random}"], "{random}: file:", "binary file"),
    # -- --fault specs (core.faults.parse_fault_spec) -------------------------------------
    row(["mission", "--fault", "nope@survey:1"], "--fault.thruster:", "'nope'"),
    row(["mission", "--fault", "bow_vertical@survey"], "--fault:", "expected",
        "'bow_vertical@survey'"),
    row(["mission", "--fault", "bow_vertical@survey:soon"], "--fault:", "'soon'"),
    row(["mission", "--fault", "bow_vertical@survey:1e12"], "--fault:", "'survey'",
        "1e+12", id="mission --fault after the end of its task"),
    row(["mission", "--fault", "bow_vertical=efficiency:2@survey:1"], "--fault.value:",
        "[0, 1]", "2.0"),
    row(["mission", "--fault", "bow_vertical=stuck_at:200,0@survey:1"],
        "--fault.azimuth_deg:", "200"),
    row(["mission", "--fault", "bow_vertical=bogus@survey:1"], "--fault.kind:", "'bogus'"),
    row(["mission", "--fault", "bow_vertical@nowhere:1"], "--fault:", "'nowhere'"),
    # -- report and bag: bags that are not bags ----------------------------------------
    row(["report"], "required", "bag"),
    row(["report", "{half_bag}", "--bogus"], "unrecognized arguments: --bogus", proc=True),
    row(["report", "{missing}"], "{missing}", "no such bag"),
    row(["report", "{random}"], "{random}", "not an MCAP file"),
    row(["report", "{empty_mcap}"], "{empty_mcap}", "not an MCAP file"),
    row(["report", "{dir}"], "{dir}", "no .mcap file"),
    row(["report", "{half_bag}", "--no-plots", "--out", "{tmp}/r1", "--mission", "{random}"],
        "{random}: file:", "binary file", id="report --mission of random bytes"),
    row(["report", "{half_bag}", "--no-plots", "--out", "{tmp}/r2", "--mission",
         "{m_rotor_radius_text}"], "turbine.rotor_radius:", "'four'",
        id="report --mission with a bad turbine"),
    row(["report", "{half_bag}", "--no-plots", "--out", "{tmp}/r3", "--vehicle",
         "{v_mass_1e300}"], "{v_mass_1e300}: mass:", "1e+300", id="report --vehicle bad"),
    row(["bag"], "required", "command"),
    row(["bag", "frob", "{half_bag}"], "invalid choice", "'frob'"),
    row(["bag", "info", "{random}"], "{random}", "not an MCAP file"),
    row(["bag", "info", "{empty_mcap}"], "{empty_mcap}", "not an MCAP file"),
    row(["bag", "repair", "{missing}"], "{missing}", "no such bag"),
    row(["bag", "repair", "{header_only}"], "{header_only}/header_only_0.mcap:",
        "nothing to repair", id="bag repair of a header-only bag"),
    row(["bag", "repair", "{empty_mcap}"], "{empty_mcap}", "not an MCAP file",
        id="bag repair of an empty file"),
    row(["bag", "repair", "{half_bag}", "--output", "{dir_full}"], "{dir_full}:",
        "exists already", id="bag repair --output into a directory that holds files"),
    # -- results and faults: checked before minutes of work -----------------------------
    row(["results", "--seeds", "0"], "--seeds", "0"),
    row(["results", "--population", "x"], "--population", "'x'"),
    row(["results", "--draws", "-1"], "--draws", "-1"),
    row(["results", "--stress-draws", "5000"], "--stress-draws", "5000"),
    row(["results", "--tasks", "nope", "--output-dir", "{tmp}/res"], "no task 'nope'",
        id="results --tasks unknown (before the study)"),
    row(["faults", "--real-time-factor", "-1"], "--real-time-factor", "-1"),
    row(["faults", "--population", "2"], "--population", "2"),
    row(["faults", "--heavy-thruster", "t99", "--output-dir", "{tmp}/f1"],
        "--heavy-thruster:", "'t99'", id="faults --heavy-thruster unknown (before the study)"),
    row(["faults", "--thrusters", "nope", "--output-dir", "{tmp}/f2"], "--thrusters:",
        "'nope'", id="faults --thrusters unknown (before the study)"),
    row(["faults", "--mission", "{m_goal_1e12}"], "tasks[0].goal[0]:", "1000000000000.0"),
    # -- study: the file and the options, before a cluster starts or a file is written --
    row(["study"], "required", "file"),
    row(["study", "{missing}"], "{missing}: file:", "cannot be read"),
    row(["study", "{random}"], "{random}: file:", "binary file"),
    row(["study", "{s_twice}"], "{s_twice}: axes.current_speed[1]:", "written twice"),
    row(["study", "{s_ok}", "--workers", "0"], "--workers", "0"),
    row(["study", "{s_ok}", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
        "--workers:", "only for the local cluster"),
    row(["study", "{s_ok}", "--scheduler", "bogus://x", "--output-dir", "{tmp}/st1"],
        "--scheduler:", "bogus://x", id="study --scheduler of an unknown kind"),
    row(["study", "{s_ok}", "--summary-only", "--output-dir", "{tmp}/st2"],
        "--summary-only:", "no points computed", id="study --summary-only of nothing"),
    row(["frobnicate"], "unknown command", "'frobnicate'"),
]


def _fill(text, files):
    return re.sub(r"\{(\w[\w.]*)\}", lambda m: str(files[m.group(1)]), text)


@pytest.mark.parametrize(("argv", "words", "proc"), REFUSED)
def test_refused_in_one_line(argv, words, proc, files, capsys, monkeypatch):
    """Status 2, one line on stderr naming what is wrong; nothing else done."""
    monkeypatch.chdir(REPO)  # the commands' default mission is relative to the repository
    before = sorted(files["tmp"].rglob("*"))
    status, out, err = _run([_fill(a, files) for a in argv], capsys, proc)
    assert sorted(files["tmp"].rglob("*")) == before  # refused before writing anything
    assert status == 2, err
    assert "Traceback" not in err + out
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for word in words:
        assert _fill(word, files) in lines[0], lines[0]


def test_refusals_cover_every_command():
    """The table has a row for each command a user can type."""
    commands = {p.values[0][0] for p in REFUSED}
    assert commands >= set(cli.COMMANDS)


# -- what must be accepted ----------------------------------------------------------------
def test_numbers_as_people_write_them_load(files):
    """``6.0e1`` and ``2e-1`` in a vehicle, ``7e-1`` and ``6.4e1`` in a mission: numbers."""
    assert load_vehicle(files["v_exponents"]).m == 60.0
    assert load_vehicle(files["v_exponents_more"]).thrusters.time_constant == pytest.approx(0.2)
    assert load_mission(files["m_exponents"]).task("transit").speed == pytest.approx(0.7)
    assert load_mission(files["m_exponents_more"]).budget.population == 64


@pytest.mark.parametrize(("argv", "then"), [
    (["optimize", "--task", "nope", "--population", "1e3", "--deadline", "1e-3", "--seed",
      "7.0", "--generations", "4e1"], "no task 'nope'"),
    (["simulate", "--mission", "{m_kind_hover}", "--ensemble", "8.0"], "tasks[0].kind"),
    (["mission", "--control-rate", "5e1", "--real-time-factor", "1.0e1", "--mission",
      "{m_goal_1e12}", "--no-record"], "tasks[0].goal[0]"),
])
def test_numbers_as_people_write_them_parse(argv, then, files, capsys, monkeypatch):
    """``1e3``, ``7.0``, ``1e-3``, ``1.0e1`` are accepted: the refusal is the later defect."""
    monkeypatch.chdir(REPO)
    status, _, err = _run([_fill(a, files) for a in argv], capsys)
    assert status == 2 and then in err and len(err.strip().splitlines()) == 1, err


def test_half_cut_bag_is_reported_with_a_warning(files, capsys):
    """``report`` and ``bag info`` read a half-cut bag up to its last chunk, and say it was cut."""
    out = files["tmp"] / "half_report"
    status, stdout, err = _run(["report", str(files["half_bag"]), "--no-plots", "--out",
                                str(out)], capsys)
    assert status == 0, err
    assert "note: bag was not closed (recorder killed?)" in stdout
    assert "bag was not closed" in (out / "report.md").read_text()
    status, stdout, err = _run(["bag", "info", str(files["half_bag"])], capsys)
    assert status == 0, err
    assert "cut short" in stdout and "bag repair" in stdout
