"""Design studies (``auv-reconfig study``): the file, the points, and the run on Dask.

What is tested and why
----------------------
* The study file is validated like the vehicle and mission files: every bad
  value fails with one line naming the file, the field and the value.
* Points: the full grid, canonical keys, ids and seeds from hashes of the
  values alone; each axis does to the vehicle, tasks and settings what it says.
* The figures across points (Pareto front, sensitivity, best per objective) on
  hand-made numbers whose answers are known, and the summary a designer reads.
* On a local Dask cluster (``slow``), the shipped small study:
  - one worker and two workers give the same result for every point, bit for bit,
    and both workers ran points, each having loaded the kernels once;
  - every socket the cluster listens on is bound to 127.0.0.1 (psutil, and the
    kernel's own table ``/proc/net/tcp``), and a raw capture on every
    non-loopback interface sees no packet to or from a cluster port while the
    study runs, where the same capture on loopback sees them (so it works);
  - a study interrupted with Ctrl-C resumes without computing a finished point
    again, and leaves no worker process behind;
  - a finished study computes nothing (it does not even reach for a scheduler);
  - a worker killed while it runs a point: the point is computed again by
    another worker process and its result is the same.
"""

import json
import os
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from auv_reconfig.app.cluster import dask_client, worker_state
from auv_reconfig.app.common import UsageError
from auv_reconfig.app.study import (
    HOLD_ENV,
    KILL_ONCE_ENV,
    POINTS,
    markdown,
    run_study,
    write_summary,
)
from auv_reconfig.core.schema import ConfigError
from auv_reconfig.core.study import (
    best_points,
    canonical,
    current,
    load_study,
    make_point,
    pareto_front,
    point_seed,
    sensitivity,
)

REPO = Path(__file__).resolve().parent.parent
SMALL = REPO / "config" / "studies" / "ci_small.yaml"
STUDIES = REPO / "config" / "studies"


def _write(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_text(text.replace("MISSION", str(REPO / "config/missions/tidal_turbine.yaml"))
                    .replace("HEAVY", str(REPO / "config/vehicles/bluerov2_heavy.yaml"))
                    .replace("RSM", str(REPO / "config/vehicles/rsm.yaml")))
    return path


BASE = "name: t\nmission: MISSION\n"


# -- the file and the points ---------------------------------------------------------------


def test_small_study_is_a_grid_of_four_points():
    study = load_study(SMALL)
    points = study.points()
    assert study.size == len(points) == 4
    assert [p.values for p in points] == [
        {"current_speed": 0.1, "stern_x": -0.1}, {"current_speed": 0.1, "stern_x": 0.0},
        {"current_speed": 0.3, "stern_x": -0.1}, {"current_speed": 0.3, "stern_x": 0.0}]
    assert len({p.id for p in points}) == 4 and len({p.seed for p in points}) == 4
    for p in points:
        assert p.key == canonical(p.values) and p.seed == point_seed(study.seed, p.key)
        assert 0 <= p.seed < 2**31


def test_point_seed_depends_on_the_study_seed_and_the_values_only():
    a = make_point(13, {"x": 0.1, "seed": 2})
    b = make_point(13, {"seed": 2, "x": 0.1})  # another axis order: the same point
    assert (a.key, a.id, a.seed) == (b.key, b.id, b.seed)
    assert a.key == '{"seed":2,"x":0.1}'
    # A regression value: the seed must not change with the Python process or version.
    assert point_seed(13, a.key) == int.from_bytes(
        __import__("hashlib").sha256(b'13|{"seed":2,"x":0.1}').digest()[:4], "big") >> 1
    assert make_point(14, a.values).seed != a.seed
    assert make_point(13, {"x": 0.1, "seed": 3}).seed != a.seed


def test_shipped_studies_load():
    for path in sorted(STUDIES.glob("*.yaml")):
        study = load_study(path)
        assert study.size >= 1 and study.problems()


@pytest.mark.parametrize("text,words", [
    (BASE + "colour: red\n", ("colour", "not a known field")),
    (BASE + "seed: 1\nseed: 2\n", ("written twice",)),
    (BASE + "axes:\n  current_sped: [0.1]\n", ("axes.current_sped", "not a known axis")),
    (BASE + "axes:\n  current_speed: [0.1, 0.1]\n", ("axes.current_speed[1]", "twice")),
    (BASE + "axes:\n  current_speed: [0.1, fast]\n", ("axes.current_speed[1]", "number")),
    (BASE + "axes:\n  current_speed: [5.0]\n", ("axes.current_speed[0]", "[0.0, 3.0]")),
    (BASE + "axes:\n  seed: {start: 0, stop: 1, num: 3}\n", ("axes.seed", "integers")),
    (BASE + "axes:\n  algorithm: [ga, pso]\n", ("axes.algorithm[1]", "one of")),
    (BASE + "axes:\n  population: [2]\n", ("axes.population[0]",)),
    (BASE + "axes:\n  uncertainty_scale: [5.0]\n", ("axes.uncertainty_scale", "added_mass")),
    (BASE + "axes:\n  aft:\n    thrusters: [stern_port]\n    along: w\n    shift: [0.1]\n",
     ("axes.aft.along", "one of")),
    (BASE + "axes:\n  aft:\n    thrusters: [stern]\n    along: x\n    shift: [0.1]\n",
     ("axes.aft.thrusters", "no thruster 'stern'")),
    (BASE + "axes:\n  vehicle: [RSM, HEAVY]\n  aft:\n    thrusters: [stern_port]\n"
     "    along: x\n    shift: [0.1]\n", ("axes.aft.thrusters", "bluerov2_heavy")),
    (BASE + "vehicle: RSM\naxes:\n  vehicle: [RSM]\n", ("vehicle", "give one")),
    (BASE + "compute: [robustness]\n", ("compute", "at least one design")),
    (BASE + "compute: [everything]\n", ("compute",)),
    (BASE + "tasks: [survey, dive]\n", ("tasks", "hub_hover")),
    (BASE + "budget:\n  population: 2\n", ("budget.population",)),
    (BASE + "budget:\n  validate: all\n", ("budget.validate", "one of")),
    ("name: t\nmission: nowhere.yaml\n", ("nowhere.yaml", "cannot be read")),
])
def test_bad_study_files_name_the_field(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path)) or "nowhere.yaml" in message
    for w in words:
        assert w in message, message


def test_integers_as_people_write_them(tmp_path):
    path = _write(tmp_path, BASE + "axes:\n  population: [6.4e1, 1e2]\n  seed: [0.0, 2]\n")
    study = load_study(path)
    assert study.axis("population").values == (64, 100)
    assert study.axis("seed").values == (0, 2)
    assert all(isinstance(v, int) for v in study.axis("population").values)


def test_a_bad_study_is_one_line_and_exit_2(tmp_path):
    path = _write(tmp_path, BASE + "axes:\n  current_speed: [0.1, 0.1]\n")
    proc = subprocess.run([sys.executable, "-m", "auv_reconfig.app.cli", "study", str(path)],
                          capture_output=True, text=True, cwd=REPO, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "axes.current_speed[1]" in proc.stderr


def test_axes_change_what_they_say(tmp_path):
    path = _write(tmp_path, BASE + "tasks: [transit, hub_hover]\nbudget: {ensemble: 2}\n"
                  "axes:\n  vehicle: [RSM, HEAVY]\n  current_speed: [0.5]\n"
                  "  current_direction_deg: [90]\n  uncertainty_scale: [2.0]\n"
                  "  algorithm: [nsga2]\n  generations: [3]\n  seed: [4]\n")
    rsm, heavy = load_study(path).problems()
    assert (rsm.vehicle.name, heavy.vehicle.name) == ("rsm", "bluerov2_heavy")
    assert [t.name for t in rsm.tasks] == ["transit", "hub_hover"]
    for t in rsm.tasks:
        assert t.current == pytest.approx((0.0, 0.5, 0.0), abs=1e-12)
    base = load_study(SMALL).missions[""].vehicle
    assert rsm.vehicle.uncertainty.added_mass == pytest.approx(2 * base.uncertainty.added_mass)
    assert rsm.vehicle.uncertainty.current_error == pytest.approx(
        [2 * e for e in base.uncertainty.current_error])
    assert rsm.vehicle.uncertainty.sensor_noise.position == pytest.approx(
        2 * base.uncertainty.sensor_noise.position)
    s = rsm.settings
    assert (s.algorithm, s.generations, s.ensemble, s.seed) == ("nsga2", 3, 2, rsm.point.seed)
    assert rsm.point.values["seed"] == 4 and rsm.point.seed != heavy.point.seed


def test_thruster_shift_and_current_helpers(tmp_path):
    path = _write(tmp_path, BASE + "axes:\n  wide:\n    thrusters: [stern_port, "
                  "stern_starboard, bow_vertical]\n    along: outboard\n    shift: [0.05]\n"
                  "  aft:\n    thrusters: [stern_port]\n    along: x\n    shift: [-0.1]\n")
    (p,) = load_study(path).problems()
    before = load_study(SMALL).missions[""].vehicle.thrusters.positions
    after = p.vehicle.thrusters.positions
    assert after[0] == pytest.approx(before[0] + [-0.1, -0.05, 0.0])  # port: -y, and aft
    assert after[1] == pytest.approx(before[1] + [0.0, 0.05, 0.0])  # starboard: +y
    assert after[2] == pytest.approx(before[2])  # on the centreline: not moved
    assert current((0.3, 0.4, 0.1), speed=1.0) == pytest.approx((0.6, 0.8, 0.1))
    assert current((0.3, 0.4, 0.0), direction_deg=180.0) == pytest.approx((-0.5, 0.0, 0.0))
    assert current((0.0, 0.0, 0.0), speed=0.2) == pytest.approx((0.2, 0.0, 0.0))


# -- figures across points -----------------------------------------------------------------


def test_pareto_front_keeps_exactly_the_non_dominated():
    xy = [(1.0, 5.0), (2.0, 3.0), (2.0, 4.0), (3.0, 3.0), (4.0, 1.0), (0.5, float("nan")),
          (5.0, 1.0), (2.0, 3.0)]
    assert pareto_front(xy) == [0, 1, 4]
    assert pareto_front([]) == []


def _result(pid, axes, j, rms, energy, lost=0, static_j=None):
    designs = {"reconfigured": {"mission": {"objective": j, "rms": rms, "energy": energy,
                                            "test_mean_rms": rms, "test_worst_rms": 2 * rms,
                                            "test_energy": energy, "lost": lost},
                                "tasks": {"hover": {"configuration": {
                                    "azimuth_deg": [0, 1], "elevation_deg": [2, 3],
                                    "kp": [1] * 6, "kd": [2] * 6,
                                    "tracking_point": [0, 0, 0]}}}}}
    if static_j is not None:
        designs["static"] = {"mission": {"objective": static_j, "rms": 2 * rms,
                                         "energy": energy, "test_mean_rms": 2 * rms,
                                         "test_worst_rms": 3 * rms, "test_energy": energy,
                                         "lost": lost}, "tasks": {}}
    return {"id": pid, "axes": axes, "designs": designs, "test_plants": 10,
            "tasks": ["hover"]}


def test_sensitivity_and_best_points_on_known_numbers(tmp_path):
    path = _write(tmp_path, BASE + "axes:\n  current_speed: [0.1, 0.3]\n  seed: [0, 1]\n")
    study = load_study(path)
    res = [_result("a", {"current_speed": 0.1, "seed": 0}, 1.0, 0.02, 900.0),
           _result("b", {"current_speed": 0.1, "seed": 1}, 3.0, 0.01, 800.0, lost=2),
           _result("c", {"current_speed": 0.3, "seed": 0}, 5.0, 0.05, 700.0),
           _result("d", {"current_speed": 0.3, "seed": 1}, float("nan"), 0.04, 600.0)]
    sens = sensitivity(res, study.axes, "reconfigured")
    assert sens["current_speed"]["median"] == [2.0, 5.0]
    assert sens["current_speed"]["count"] == [2, 1]  # the NaN point is left out
    assert sens["current_speed"]["effect"] == 3.0
    assert sens["seed"]["median"] == [3.0, 3.0] and sens["seed"]["effect"] == 0.0
    best = best_points(res, "reconfigured")
    assert best["objective"]["id"] == "a" and best["rms"]["id"] == "b"
    assert best["energy"]["id"] == "d" and best["lost"]["id"] == "a"


def test_summary_a_designer_reads(tmp_path):
    path = _write(tmp_path, BASE + "compute: [reconfigured, static, robustness]\n"
                  "axes:\n  current_speed: [0.1, 0.3]\n")
    study = load_study(path)
    points = study.points()
    res = [_result(points[0].id, points[0].values, 1.0, 0.02, 900.0, static_j=2.0),
           _result(points[1].id, points[1].values, 3.0, 0.01, 800.0, static_j=2.5)]
    docs = {r["id"]: {"result": r, "run": {"wall_s": 1.0, "pid": 1}} for r in res}
    write_summary(study, tmp_path, docs, {"computed": 2, "wall_s": 3.0, "workers": 2})
    text = (tmp_path / "summary.md").read_text()
    for words in ("## Best designs per objective", "## Pareto front: tracking against energy",
                  "## Sensitivity of the objective to each axis", "current_speed 0.1",
                  "reconfiguration is better at 1 of 2 points", "median +15%", "from -20% to +50%",
                  "pareto.png", "sensitivity.png", "2 of 2 points"):
        assert words in text, words
    for png in ("pareto.png", "sensitivity.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    partial = markdown(study, res[:1], {"computed": 1, "wall_s": 1.0, "workers": 1})
    assert "**Partial**: 1 points are not computed yet" in partial


def test_results_of_another_study_are_not_mixed_in(tmp_path):
    out = tmp_path / "out"
    (out / POINTS).mkdir(parents=True)
    study = load_study(SMALL)
    pid = study.points()[0].id
    (out / POINTS / f"{pid}.json").write_text(json.dumps({"result": {"study_hash": "0" * 16},
                                                          "run": {}}))
    (out / POINTS / "cut.json").write_text('{"result": {"study_ha')  # cut short: ignored
    with pytest.raises(UsageError, match="another study"):
        run_study(study, out, scheduler="tcp://127.0.0.1:9", progress=False, log=lambda _: 0)


# -- on a local cluster --------------------------------------------------------------------


def _results(out):
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / POINTS).glob("*.json"))}


def _stamps(out):
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes())
            for p in sorted((out / POINTS).glob("*.json"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small study on one worker: the results every other run must reproduce."""
    out = tmp_path_factory.mktemp("one_worker")
    with dask_client(workers=1) as client:
        res = run_study(load_study(SMALL), out, client=client, progress=False, log=lambda _: 0)
        states = client.run(worker_state)
    assert res["computed"] == 4 and res["failed"] == 0
    return {"out": out, "docs": _results(out), "states": states}


class Capture:
    """TCP ports of every packet seen on some interfaces (AF_PACKET raw sockets)."""

    ETH_P_ALL = 0x0003

    def __init__(self, interfaces):
        self.socks = {}
        for name in interfaces:
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(self.ETH_P_ALL))
            s.bind((name, 0))
            s.setblocking(False)
            self.socks[s] = name
        self.ports = {name: [] for name in interfaces}
        self.packets = dict.fromkeys(interfaces, 0)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            ready, _, _ = select.select(list(self.socks), [], [], 0.1)
            for s in ready:
                while True:
                    try:
                        frame = s.recv(65535)
                    except BlockingIOError:
                        break
                    name = self.socks[s]
                    self.packets[name] += 1
                    ports = self._tcp_ports(frame)
                    if ports:
                        self.ports[name].append(ports)

    @staticmethod
    def _tcp_ports(frame):
        if len(frame) < 14:
            return None
        kind = struct.unpack("!H", frame[12:14])[0]
        if kind == 0x0800 and len(frame) >= 34 and frame[23] == 6:
            at = 14 + 4 * (frame[14] & 0x0F)
        elif kind == 0x86DD and len(frame) >= 54 and frame[20] == 6:
            at = 54
        else:
            return None
        return struct.unpack("!HH", frame[at:at + 4]) if len(frame) >= at + 4 else None

    def close(self):
        """Stop capturing."""
        self.stop.set()
        self.thread.join(5)
        for s in self.socks:
            s.close()

    def count(self, name, ports):
        """Packets seen on interface ``name`` with a source or destination port in ``ports``."""
        return sum(1 for a, b in self.ports[name] if a in ports or b in ports)


def _outside_interfaces():
    return sorted(n for n in os.listdir("/sys/class/net") if n != "lo"
                  and (Path("/sys/class/net") / n / "operstate").read_text().strip() != "down")


def _cluster_listeners():
    """(pid, ip, port) of every listening inet socket of this process and its children."""
    out = []
    for proc in [psutil.Process(), *psutil.Process().children(recursive=True)]:
        try:
            conns = proc.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out += [(proc.pid, c.laddr.ip, c.laddr.port) for c in conns
                if c.status == psutil.CONN_LISTEN]
    return out


def _proc_net_listeners(ports):
    """(table, hex address) of LISTEN entries for ``ports`` in /proc/net/tcp and tcp6."""
    found = []
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            address, port = fields[1].split(":")
            if fields[3] == "0A" and int(port, 16) in ports:
                found.append((table, address))
    return found


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory):
    """The small study on two workers, captured on every interface while it runs."""
    out = tmp_path_factory.mktemp("two_workers")
    outside = _outside_interfaces()
    try:
        capture, why = Capture(["lo", *outside]), ""
    except OSError as exc:  # PermissionError without CAP_NET_RAW
        capture, why = None, f"no raw packet capture here ({exc})"
    try:
        with dask_client(workers=2) as client:
            res = run_study(load_study(SMALL), out, client=client, progress=False,
                            log=lambda _: 0)
            states = client.run(worker_state)
            listeners = _cluster_listeners()
            ports = {port for _, _, port in listeners}
            kernel_table = _proc_net_listeners(ports)
            scheduler_port = int(client.scheduler.address.rsplit(":", 1)[1])
    finally:
        if capture is not None:
            capture.close()
    return {"out": out, "res": res, "docs": _results(out), "states": states,
            "listeners": listeners, "ports": ports, "kernel_table": kernel_table,
            "scheduler_port": scheduler_port, "capture": capture, "why": why,
            "outside": outside}


@pytest.mark.slow
def test_one_and_two_workers_give_the_same_results_bit_for_bit(reference, two_workers):
    one, two = reference["docs"], two_workers["docs"]
    assert two_workers["res"]["computed"] == 4 and set(one) == set(two)
    for pid in one:
        assert json.dumps(one[pid]["result"], sort_keys=True) == \
            json.dumps(two[pid]["result"], sort_keys=True), pid
    # Both workers took points, and each loaded the compiled kernels exactly once.
    assert len({d["run"]["pid"] for d in two.values()}) == 2
    assert sorted(s["count"] for s in two_workers["states"].values()) == [1, 1]
    assert [s["count"] for s in reference["states"].values()] == [1]
    assert all(d["run"]["kernels_loaded"] == 1 for d in [*one.values(), *two.values()])
    text = (two_workers["out"] / "summary.md").read_text()
    assert "4 of 4 points" in text and "on 2 Dask workers" in text
    rows = (two_workers["out"] / "points.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("id,current_speed,stern_x,point_seed")


@pytest.mark.slow
def test_every_cluster_socket_listens_on_loopback_only(two_workers):
    listeners = two_workers["listeners"]
    # The scheduler (and its HTTP routes), two nannies and two workers at least.
    assert len(listeners) >= 5 and two_workers["scheduler_port"] in two_workers["ports"]
    assert {ip for _, ip, _ in listeners} == {"127.0.0.1"}, listeners
    table = two_workers["kernel_table"]
    assert table and all(t == ("tcp", "0100007F") for t in table), table


@pytest.mark.slow
def test_no_cluster_traffic_on_any_other_interface(two_workers):
    capture = two_workers["capture"]
    if capture is None:
        pytest.skip(two_workers["why"])
    ports = two_workers["ports"]
    # The capture works: it saw the cluster's traffic on loopback.
    assert capture.count("lo", ports) > 0
    for name in two_workers["outside"]:
        assert capture.count(name, ports) == 0, (name, capture.ports[name][:10])


@pytest.mark.slow
def test_a_finished_study_computes_nothing(reference, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(reference["out"], out)
    before = _stamps(out)
    # An unreachable scheduler: the run must not even need one.
    res = run_study(load_study(SMALL), out, scheduler="tcp://127.0.0.1:9", progress=False,
                    log=lambda _: 0)
    assert (res["computed"], res["done_before"], res["done"]) == (0, 4, 4)
    assert _stamps(out) == before


@pytest.mark.slow
def test_an_interrupted_study_resumes_without_recomputing(reference, tmp_path):
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "auv_reconfig.app.cli", "study", str(SMALL), "--output-dir",
           str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    # Points after the first wait for a gate that never opens: the interruption comes
    # with points left to compute however fast the machine is.
    held = {**env, HOLD_ENV: str(tmp_path / "gate")}
    # SIGINT as in a terminal, even when this test runs where it is ignored (a background
    # job of a non-interactive shell).
    proc = subprocess.Popen([*cmd, "--workers", "1"], cwd=REPO, env=held,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 240  # a guard against a hang, not a measurement
        while not list((out / POINTS).glob("*.json")) and proc.poll() is None:
            assert time.monotonic() < deadline, "no point finished"
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stdout + stderr
    assert "interrupted" in stderr and "Traceback" not in stdout + stderr
    _, alive = psutil.wait_procs(children, timeout=60)
    assert not alive, alive  # no worker left running
    first = _stamps(out)
    assert 1 <= len(first) < 4, stdout
    resumed = subprocess.run([*cmd, "--workers", "2"], cwd=REPO, env=env, capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    k = len(first)
    assert f"4 points, {k} done, {4 - k} to compute" in resumed.stdout
    assert f"{4 - k} computed now" in resumed.stdout
    after = _stamps(out)
    assert {n: after[n] for n in first} == first  # a finished point is never written again
    docs = _results(out)
    assert set(docs) == set(reference["docs"])
    for pid, doc in docs.items():
        assert doc["result"] == reference["docs"][pid]["result"], pid


@pytest.mark.slow
def test_a_killed_worker_costs_only_its_attempt(reference, tmp_path, monkeypatch):
    marker = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE_ENV, str(marker))
    out = tmp_path / "killed_worker"
    with dask_client(workers=2) as client:
        res = run_study(load_study(SMALL), out, client=client, progress=False, log=lambda _: 0)
    assert marker.exists(), "no worker was killed"
    point_id, killed_pid = marker.read_text().split()
    assert (res["computed"], res["failed"]) == (4, 0)
    docs = _results(out)
    assert int(killed_pid) != docs[point_id]["run"]["pid"]  # another process computed it
    for pid, doc in docs.items():
        assert doc["result"] == reference["docs"][pid]["result"], pid


# -- the README's commands, as a user types them -------------------------------------------


def _same_results(out, reference):
    docs = _results(out)
    assert set(docs) <= set(reference["docs"])
    for pid, doc in docs.items():
        assert doc["result"] == reference["docs"][pid]["result"], pid
    return docs


@pytest.mark.slow
def test_readme_study_commands_run_as_written(reference, tmp_path, ros_env):
    """The PATH script in a fresh shell after ``source tools/env.sh``, each README form.

    The spawned Dask workers import the main script again: an unguarded script ran
    the command once more in each of them and the nannies failed to start.
    """
    import readme

    work = readme.workdir(tmp_path)
    two = readme.run("auv-reconfig study config/studies/ci_small.yaml --workers 2 "
                     "--output-dir ci_small_2w", work, ros_env)
    assert two.returncode == 0, two.stdout + two.stderr
    assert "(4 of 4 points, 4 computed now" in two.stdout
    assert len(_same_results(work / "ci_small_2w", reference)) == 4
    default = readme.run("auv-reconfig study config/studies/ci_small.yaml", work, ros_env)
    assert default.returncode == 0, default.stdout + default.stderr
    assert len(_same_results(work / "results" / "studies" / "ci_small", reference)) == 4
    part = readme.run("auv-reconfig study config/studies/ci_small.yaml --limit 2 "
                      "--output-dir ci_small_part --no-progress", work, ros_env)
    assert part.returncode == 0, part.stdout + part.stderr
    assert len(_same_results(work / "ci_small_part", reference)) == 2
    summary = readme.run("auv-reconfig study config/studies/ci_small.yaml --summary-only "
                         "--output-dir ci_small_part", work, ros_env)
    assert summary.returncode == 0, summary.stdout + summary.stderr
    assert "from 2 of 4 points" in summary.stdout
    assert "**Partial**: 2 points" in (work / "ci_small_part" / "summary.md").read_text()


@pytest.mark.slow
def test_readme_study_on_an_existing_scheduler(reference, tmp_path, ros_env):
    """``--scheduler tcp://127.0.0.1:8786``: a cluster started beforehand, as the README says."""
    import readme
    from distributed import LocalCluster

    work = readme.workdir(tmp_path)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      scheduler_port=8786, dashboard_address=None,
                      worker_dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"},
                      scheduler_kwargs={"dashboard": False,
                                        "dashboard_address": "127.0.0.1:0"}):
        proc = readme.run("auv-reconfig study config/studies/ci_small.yaml --scheduler "
                          "tcp://127.0.0.1:8786", work, ros_env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert len(_same_results(work / "results" / "studies" / "ci_small", reference)) == 4


def test_every_script_guards_its_entry_point():
    """A script's command runs under ``if __name__ == '__main__'`` only (spawned workers)."""
    import ast

    scripts = [p for p in (REPO / "scripts").iterdir() if p.is_file()]
    scripts += sorted((REPO / "bench").glob("*.py")) + sorted((REPO / "tools").glob("*.py"))
    assert scripts
    for path in scripts:
        tree = ast.parse(path.read_text(), str(path))
        # What runs the command: main(), console(), sys.exit(...) at the top level.
        calls = [n for n in tree.body if isinstance(n, ast.Expr)
                 and isinstance(n.value, ast.Call)
                 and ast.unparse(n.value.func) in ("main", "console", "sys.exit")]
        assert not calls, f"{path.name}: the command runs at import, line {calls[0].lineno}"
