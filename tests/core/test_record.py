"""persmon demo --record: a rosbag2 MCAP bag read back with independent readers, evaluate-bag
against the live monitor, and the patrolling_sim export against that project's layout."""

from __future__ import annotations

import csv
import json
import struct
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from persmon_planner.instance import load_instance
from persmon_planner.scenario import default_instance_path

# one worker runs this module: its module-scoped fixture (a demo run or a team of nodes) is built once, not
# once per pytest-xdist worker
pytestmark = pytest.mark.xdist_group("test_record")


EXE = Path(sys.executable).parent / "persmon"
QOS_FIELDS = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
              "liveliness_lease_duration", "avoid_ros_namespace_conventions"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "demo"
    # base motion: the bag then also holds the bases' standard odom / goal_pose traffic
    p = subprocess.run([str(EXE), "demo", "--record", "--motion", "base", "--speed-cv", "0.1", "--speed", "60",
                        "--no-plot", "--duration", "600", "--out", str(out)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "recorded" in p.stdout and "ros2 bag info" in p.stdout, p.stdout
    return out


def cdr_string(raw: bytes) -> str:
    """std_msgs/String in CDR, decoded by hand: 4-byte encapsulation header, uint32 length, bytes + NUL."""
    assert raw[:2] in (b"\x00\x01", b"\x00\x00")  # CDR little / big endian
    fmt = "<I" if raw[1] == 1 else ">I"
    (n,) = struct.unpack(fmt, raw[4:8])
    return raw[8:8 + n - 1].decode()


def test_metadata_is_rosbag2_v9(run):
    meta = yaml.safe_load((run / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] and all((run / "bag" / f).is_file() for f in meta["relative_file_paths"])
    assert isinstance(meta["custom_data"], dict)  # rosbag2 decodes it as a map
    assert isinstance(meta["ros_distro"], str) and meta["compression_mode"] == "" == meta["compression_format"]
    assert meta["duration"]["nanoseconds"] > 0 and meta["starting_time"]["nanoseconds_since_epoch"] > 0
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"]
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert {"/persmon/instance", "/persmon/plan", "/persmon/visits", "/persmon/latency", "/persmon/status",
            "/clock", "/persmon/markers", "/robot_0/pose", "/robot_1/pose"} <= set(topics)
    for t in topics.values():
        tm = t["topic_metadata"]
        assert tm["serialization_format"] == "cdr" and tm["type_description_hash"].startswith("RIHS01_")
        assert isinstance(tm["offered_qos_profiles"], list)  # v9: a list of QoS maps, not a string
        assert all(set(q) == QOS_FIELDS for q in tm["offered_qos_profiles"])
    assert topics["/persmon/plan"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert topics["/persmon/markers"]["topic_metadata"]["type"] == "visualization_msgs/msg/MarkerArray"
    assert topics["/robot_0/pose"]["topic_metadata"]["type"] == "geometry_msgs/msg/PoseStamped"
    assert sum(t["message_count"] for t in topics.values()) == meta["message_count"]


def test_mcap_file_read_raw(run):
    """The mcap package (not rosbags) reads the file: channels, schemas, counts, and the visits."""
    from mcap.reader import make_reader

    meta = yaml.safe_load((run / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    with open(run / "bag" / meta["relative_file_paths"][0], "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == meta["message_count"]
        chans = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in chans.values())
        assert {s.encoding for s in summary.schemas.values()} <= {"ros2msg", "ros2idl"}
        assert summary.schemas[chans["/persmon/markers"].schema_id].name == "visualization_msgs/msg/MarkerArray"
        seen: Counter[str] = Counter()
        visits = []
        for _, channel, message in reader.iter_messages():
            seen[channel.topic] += 1
            if channel.topic == "/persmon/visits":
                visits.append(json.loads(cdr_string(message.data)))
    assert dict(seen) == {k: v for k, v in counts.items() if v}
    rows = list(csv.DictReader(open(run / "visits.csv")))
    key = lambda d: (float(d["arrive"]), int(d["robot"]), str(d["vertex"]))  # noqa: E731
    assert sorted(map(key, visits)) == sorted(map(key, rows))


def test_bases_talk_standard_messages_on_robot_topics(run):
    """What ``ros2 topic echo /robot_0/odom`` and ``/robot_0/goal_pose`` show during a run, as the
    recorder (another process) received it over DDS: nav_msgs/Odometry and geometry_msgs/PoseStamped
    in frame map at the vertices' positions, every field of the standard types decoded."""
    from rosbags.highlevel import AnyReader

    inst = load_instance(default_instance_path())
    xy = np.c_[[v.x for v in inst.vertices], [v.y for v in inst.vertices]]
    odom, goals = [], []
    with AnyReader([run / "bag"]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/robot_0/odom"] == "nav_msgs/msg/Odometry"
        assert types["/robot_0/goal_pose"] == "geometry_msgs/msg/PoseStamped"
        conns = [c for c in reader.connections if c.topic in ("/robot_0/odom", "/robot_0/goal_pose")]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            (odom if conn.topic.endswith("odom") else goals).append(msg)
    assert len(odom) > 50 and len(goals) > 5
    for g in goals:
        assert g.header.frame_id == "map"
        p, q = g.pose.position, g.pose.orientation
        assert np.hypot(*(xy - [p.x, p.y]).T).min() < 1e-6  # a vertex of the instance
        assert q.x == 0 and q.y == 0 and abs(q.z ** 2 + q.w ** 2 - 1) < 1e-9  # a yaw, unit quaternion
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in odom]
    assert all(m.header.frame_id == "odom" and m.child_frame_id == "base_link" for m in odom)
    assert all(np.isfinite([m.pose.pose.position.x, m.pose.pose.position.y]).all() for m in odom)
    assert 0 <= min(stamps) and 300 < max(stamps) <= 600 + 1e-9  # stamped in simulated time (of a 600 s run)


def raw_bag(run) -> tuple[list[dict], dict, float]:
    """The bag read with the mcap package and hand-decoded CDR (no persmon code): the visits (each
    message a ``visit``, or a robot's ``visits`` batch), the instance document and the last /clock."""
    from mcap.reader import make_reader

    meta = yaml.safe_load((run / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    visits, doc, clock = [], None, 0.0
    with open(run / "bag" / meta["relative_file_paths"][0], "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            if channel.topic == "/persmon/visits":
                m = json.loads(cdr_string(message.data))
                visits += [{**e, "robot": m["robot"]} for e in m["visits"]] if m.get("type") == "visits" else [m]
            elif channel.topic == "/persmon/instance":
                doc = json.loads(cdr_string(message.data))["document"]
            elif channel.topic == "/clock":  # rosgraph_msgs/Clock: int32 sec, uint32 nanosec after the header
                fmt = "<iI" if message.data[1] == 1 else ">iI"
                sec, nsec = struct.unpack(fmt, message.data[4:12])
                clock = max(clock, sec + nsec * 1e-9)
    assert doc is not None and visits
    return visits, doc, clock


def test_evaluate_bag_equals_the_live_monitor(run):
    """The latency table of ``evaluate-bag`` and of the live monitor (summary.json) against the
    independent reference (tests/reference/timed_walks.gaps_of_visits: occupants counted event by
    event in exact arithmetic) on the bag's own visits, read without persmon: per vertex the largest
    gap, the visit counts, and the vertices over r(v) (a gap, or the time since the last departure
    at the end of the run)."""
    from reference import timed_walks as ref

    p = subprocess.run([str(EXE), "evaluate-bag", str(run / "bag")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    summary = json.loads((run / "summary.json").read_text())
    visits, doc, clock = raw_bag(run)
    g = ref.Graph(doc)
    ids = [str(v) for v in g.ids]
    by_vertex = Counter(str(v["vertex"]) for v in visits)
    gaps = ref.gaps_of_visits([(str(v["vertex"]), v["arrive"], v["depart"]) for v in visits], since=0)
    want = {vid: (float(max((x for _, x in gaps.get(vid, [])), default=0)) if by_vertex[vid] >= 2 else None)
            for vid in ids}
    assert set(want) == set(got["latency"]) == {str(v) for v in load_instance(default_instance_path()).ids}
    for vid in ids:
        w, e = want[vid], got["latency"][vid]
        assert (w is None) == (e is None) and (w is None or abs(w - e) <= 1e-9), (vid, w, e)
    assert got["visit_count"] == dict(by_vertex) and got["visits"] == len(visits)
    end = max([clock] + [float(v["arrive"]) for v in visits])
    last = {vid: max(float(v["depart"]) for v in visits if str(v["vertex"]) == vid) for vid in by_vertex}
    r = dict(zip(ids, g.latency))
    over = sorted(vid for vid in ids if r[vid] is not None and (
        (want[vid] is not None and want[vid] > r[vid] + 1e-9) or (vid in last and end - last[vid] > r[vid] + 1e-9)))
    assert sorted(map(str, got["violations"])) == over
    assert max(x for x in want.values() if x is not None) == pytest.approx(got["max_latency"], abs=1e-9)
    # measured: 112 visits, 100 gaps, vertices 0, 2 and 6 over r(v) (speed_cv 0.1 on a plan without slack)
    assert sum(len(x) for x in gaps.values()) > 50 and over
    # and the live monitor reported the same table
    live = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    assert got["latency"].keys() == live.keys() and all(
        (got["latency"][k] is None) == (live[k] is None)
        and (live[k] is None or abs(got["latency"][k] - live[k]) <= 1e-9)
        for k in live)
    assert got["visits"] == summary["visits"]
    assert got["violations"] == summary["latency"]["violations"]
    assert got["max_latency"] == summary["latency"]["max_latency"]


def test_export_patrolling_sim_layout(run, tmp_path):
    out = tmp_path / "ps"
    p = subprocess.run([str(EXE), "export", str(run), "--format", "patrolling_sim", "-o", str(out), "--name", "exp1"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    inst = load_instance(default_instance_path())
    # experiments.txt lists the experiment prefix; patrolling_sim's scripts append _idleness.csv to it
    exp = (out / "experiments.txt").read_text().splitlines()[-1]
    idl_lines = Path(exp + "_idleness.csv").read_text().splitlines()
    tr_lines = Path(exp + "_timeresults.csv").read_text().splitlines()
    assert idl_lines[0] == "Time;Robot;Node;Idleness;Interferences"
    assert tr_lines[0] == "Time;Idleness min;Idleness avg;Idleness stddev;Idleness max;Interferences"
    # idleness: one row per visit, arrival to arrival at the node (first visit: since t = 0), %.1f
    visits = sorted(csv.DictReader(open(run / "visits.csv")), key=lambda d: float(d["arrive"]))
    assert len(idl_lines) - 1 == len(visits)
    last: dict[int, float] = {}
    want_rows, vals = [], []
    # the Interferences column: encounters so far, those the monitor's summary counted (field_metrics)
    meets = [e[0] for e in json.loads((run / "summary.json").read_text())["interferences"]["events"]]
    for v in visits:  # recomputed here from the monitor's visits.csv
        k = inst.ids.index(type(inst.ids[0])(v["vertex"]))
        a = float(v["arrive"])
        want_rows.append(f"{a:.1f};{v['robot']};{k};{a - last.get(k, 0.0):.1f};{sum(1 for m in meets if m <= a)}")
        vals.append(a - last.get(k, 0.0))
        last[k] = a
    assert Counter(idl_lines[1:]) == Counter(want_rows)
    assert all(0 <= int(line.split(";")[2]) < inst.n for line in idl_lines[1:])
    # timeresults: every 180 s, running stats over the idleness values so far
    arr = np.array([float(v["arrive"]) for v in visits])
    assert len(tr_lines) - 1 == int(600 // 180)
    for line in tr_lines[1:]:
        t, mn, avg, sd, mx, intf = line.split(";")
        so_far = np.array(vals)[arr <= float(t)]
        assert float(mx) == pytest.approx(so_far.max(), abs=0.05)
        assert float(avg) == pytest.approx(so_far.mean(), abs=0.05)
        assert float(sd) == pytest.approx(so_far.std(), abs=0.05)
        want_min = 0.0  # monitor.cpp: if (idl < min_idleness || min_idleness < 0.1) min_idleness = idl
        for x in so_far:
            if x < want_min or want_min < 0.1:
                want_min = x
        assert float(mn) == pytest.approx(want_min, abs=0.05)
        assert int(intf) == sum(1 for m in meets if m <= float(t)) and float(t) % 180 == 0


@pytest.fixture(scope="module")
def markov_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec_markov") / "demo"
    p = subprocess.run([str(EXE), "demo", "--kind", "markov", "--record", "--no-viz", "--no-plot", "--speed", "150",
                        "--duration", "600", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def uniform_exposure(arrivals: np.ndarray, low: float, high: float, t0: float, t1: float, dt: float = 0.01) -> float:
    """Expected detections per unit psi of events appearing in (t0, t1] at one vertex, by a midpoint
    rule over the appearance time t: an event of duration L ~ U(low, high) is caught iff the first
    arrival a(t) >= t comes within L, so it contributes P(L >= a(t) - t)."""
    t = np.arange(t0 + dt / 2, t1, dt)
    a = np.sort(arrivals)
    k = np.searchsorted(a, t, side="left")
    wait = np.where(k < len(a), a[np.minimum(k, len(a) - 1)] - t, np.inf)
    surv = np.clip((high - wait) / (high - low), 0.0, 1.0) if high > low else (wait <= high).astype(float)
    return float(surv.sum() * dt)


def test_evaluate_bag_on_a_markov_run_equals_the_live_monitor(markov_run):
    """Chapter 4 run: the latency table recomputed from the bag, and the detections, equal what the
    live monitor reported (summary.json); the expected detections given the visits match a direct
    numerical integration of eq. 4.3 conditioned on the recorded arrivals."""
    p = subprocess.run([str(EXE), "evaluate-bag", str(markov_run / "bag")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    summary = json.loads((markov_run / "summary.json").read_text())
    assert got["kind"] == "markov" == summary["plan"]["kind"]
    live = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    assert got["latency"].keys() == live.keys() and all(
        (got["latency"][k] is None) == (live[k] is None)
        and (live[k] is None or abs(got["latency"][k] - live[k]) <= 1e-9)
        for k in live)
    assert got["visit_count"] == {str(v["vertex"]): v["visits"] for v in summary["latency"]["vertices"]}
    assert got["visits"] == summary["visits"] and got["violations"] == summary["latency"]["violations"]
    # the monitor's final detection summary is in the bag (published at stop_at), equal to summary.json's
    det = got["detections"]
    assert det["monitor"] == summary["detections"] and summary["detections"]["events"] > 0
    # expected detections given the visits, recomputed here from visits.csv
    inst = load_instance(default_instance_path())
    rows = list(csv.DictReader(open(markov_run / "visits.csv")))
    t0, t1 = det["window"]
    longest = max(v.duration.high for v in inst.vertices)  # every event of (t0, t1] is decided by the end
    assert t0 == 0.0 and summary["time"] - longest - 1 <= t1 <= summary["time"] - longest
    for j, vid in enumerate(inst.ids):
        d = inst.vertices[j].duration
        arr = np.array([float(r["arrive"]) for r in rows if r["vertex"] == str(vid)])
        want = inst.psi[j] * uniform_exposure(arr[arr > t0], d.low, d.high, t0, t1)
        assert det["expected_per_unit_rate"][str(vid)] == pytest.approx(want, rel=1e-3, abs=1e-3), vid
        assert det["visit_frequency"][str(vid)] == pytest.approx(len(arr) / summary["time"])
