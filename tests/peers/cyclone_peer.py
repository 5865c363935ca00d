#!/usr/bin/env python3
"""Eclipse Cyclone DDS test peer for tiltcal (ROS 2 wire conventions, loopback only).

Run with the venv created by tests/peers/setup_venv.sh:

    .venv/bin/python tests/peers/cyclone_peer.py [--domain N]            # JSON-lines server
    .venv/bin/python tests/peers/cyclone_peer.py selftest --domain 150   # self-test

Protocol: one JSON command per line on stdin, exactly one JSON reply per line on
stdout (flushed).  Blank lines are ignored (no reply).  Logs go to stderr.
If a command carries an "id" field it is echoed in the reply.  Non-finite floats
(NaN, inf) are sent as null so the output is strict JSON.

Commands (Peer.cmd_*): publish_imu, subscribe_attitude, stall_attitude, collect_attitude,
call_trigger, get_parameters, set_parameters, ping, quit.  Beyond the fields
the tests rely on, replies may carry extras: publish_imu "elapsed_s",
"matched" and, when reliable, "acked" (wait_for_acks, "ack_timeout_s", default
5); collect_attitude "timed_out" and "matched"; get_parameters the array values
("byte_array" ... "string_array").  Optional inputs: publish_imu "gyro"
([[gx,gy,gz],...]); subscribe_attitude "reliable" (default true);
collect_attitude "topic" (default: the last subscribed); set_parameters infers
"type" when exactly one value field is given.
"""

import os
import sys
import tempfile

# --------------------------------------------------------------------------
# Cyclone configuration: loopback only.  Must be in place before cyclonedds is
# imported / the first participant is created.
# --------------------------------------------------------------------------
CYCLONE_XML = (
    '<CycloneDDS><Domain Id="any"><General><Interfaces>'
    '<NetworkInterface address="127.0.0.1"/></Interfaces>'
    '<AllowMulticast>false</AllowMulticast></General><Discovery>'
    '<ParticipantIndex>auto</ParticipantIndex>'
    '<MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>'
    '<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
)


def _install_cyclone_config():
    # A cross-host test runs the peer in a network namespace of its own, on
    # a veth pair: it names the pair's addresses (never another interface).
    xml = CYCLONE_XML
    address = os.environ.get("TILTCAL_CYCLONE_ADDRESS")
    peer = os.environ.get("TILTCAL_CYCLONE_PEER")
    if address:
        xml = xml.replace('address="127.0.0.1"/></Interfaces>', 'address="%s"/></Interfaces>' % address)
        if peer:
            xml = xml.replace('<Peer address="127.0.0.1"/>', '<Peer address="%s"/>' % peer)
        else:
            # Discovery by multicast on that interface alone, as DDS does by default.
            xml = xml.replace('<AllowMulticast>false</AllowMulticast>', '<AllowMulticast>true</AllowMulticast>')
            xml = xml.replace('<Peers><Peer address="127.0.0.1"/></Peers>', '')
    fd, path = tempfile.mkstemp(prefix="tiltcal-cyclone-", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(xml)
    os.environ["CYCLONEDDS_URI"] = "file://" + path
    return path


_CONFIG_PATH = _install_cyclone_config()


def _remove_config():
    try:
        os.unlink(_CONFIG_PATH)
    except OSError:
        pass


import atexit  # noqa: E402

atexit.register(_remove_config)  # os._exit paths call _remove_config themselves

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import queue  # noqa: E402
import random  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from dataclasses import dataclass  # noqa: E402

from cyclonedds.core import (  # noqa: E402
    InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet,
)
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import (  # noqa: E402
    array, float64, int32, int64, sequence, uint8, uint32, uint64,
)
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402


def log(*args):
    print("[cyclone_peer %d]" % os.getpid(), *args, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------
# ROS 2 types (DDS type names per ROS conventions, fields in IDL order)
# --------------------------------------------------------------------------
@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Vector3_(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Imu_(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header_
    orientation: Quaternion_
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3_
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3_
    linear_acceleration_covariance: array[float64, 9]


@dataclass
class Attitude_(IdlStruct, typename="tiltcal_msgs::msg::dds_::Attitude_"):
    header: Header_
    inclination: float64
    toolface: float64
    gravity: float64
    inclination_sigma: float64
    toolface_sigma: float64
    band: uint8
    quadrant: uint8
    stage: uint8
    status: uint8
    calibration_id: str


@dataclass
class KeyValue_(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str
    value: str


@dataclass
class DiagnosticStatus_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue_]


@dataclass
class DiagnosticArray_(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header_
    status: sequence[DiagnosticStatus_]


def diagnostics_to_dict(d):
    return {
        "sec": d.header.stamp.sec,
        "status": [
            {"level": st.level, "name": st.name, "message": st.message,
             "hardware_id": st.hardware_id, "values": {kv.key: kv.value for kv in st.values}}
            for st in d.status
        ],
    }


@dataclass
class ParameterValue_(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8
    bool_value: bool
    integer_value: int64
    double_value: float64
    string_value: str
    byte_array_value: sequence[uint8]
    bool_array_value: sequence[bool]
    integer_array_value: sequence[int64]
    double_array_value: sequence[float64]
    string_array_value: sequence[str]


@dataclass
class Parameter_(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str
    value: ParameterValue_


@dataclass
class SetParametersResult_(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool
    reason: str


# Service wire structs, rmw_cyclonedds mapping: {uint64 guid; int64 seq} + fields.
@dataclass
class TriggerRequestWire(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Request_"):
    guid: uint64
    seq: int64
    structure_needs_at_least_one_member: uint8


@dataclass
class TriggerResponseWire(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Response_"):
    guid: uint64
    seq: int64
    success: bool
    message: str


@dataclass
class MoveToRequestWire(IdlStruct, typename="tiltcal_msgs::srv::dds_::MoveTo_Request_"):
    guid: uint64
    seq: int64
    inclination: float64
    toolface: float64


@dataclass
class MoveToResponseWire(IdlStruct, typename="tiltcal_msgs::srv::dds_::MoveTo_Response_"):
    guid: uint64
    seq: int64
    success: bool
    message: str
    inclination: float64
    toolface: float64


@dataclass
class RecordStationRequestWire(IdlStruct, typename="tiltcal_msgs::srv::dds_::RecordStation_Request_"):
    guid: uint64
    seq: int64
    inclination: float64
    toolface: float64
    settle_time: float64
    sample_count: uint32
    duration: float64


@dataclass
class RecordStationResponseWire(IdlStruct, typename="tiltcal_msgs::srv::dds_::RecordStation_Response_"):
    guid: uint64
    seq: int64
    success: bool
    message: str
    station_id: uint32
    mean: array[float64, 3]
    spread: array[float64, 3]
    count: uint32


@dataclass
class GetParametersRequestWire(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Request_"):
    guid: uint64
    seq: int64
    names: sequence[str]


@dataclass
class GetParametersResponseWire(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Response_"):
    guid: uint64
    seq: int64
    values: sequence[ParameterValue_]


@dataclass
class SetParametersRequestWire(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Request_"):
    guid: uint64
    seq: int64
    parameters: sequence[Parameter_]


@dataclass
class SetParametersResponseWire(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Response_"):
    guid: uint64
    seq: int64
    results: sequence[SetParametersResult_]


# ParameterType
PT_NOT_SET, PT_BOOL, PT_INTEGER, PT_DOUBLE, PT_STRING = 0, 1, 2, 3, 4
PT_BYTE_ARRAY, PT_BOOL_ARRAY, PT_INTEGER_ARRAY, PT_DOUBLE_ARRAY, PT_STRING_ARRAY = 5, 6, 7, 8, 9

# --------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def qos_imu(reliable):
    if reliable:
        return Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=10)),
                   Policy.History.KeepAll, Policy.Durability.Volatile, XCDR1)
    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5),
               Policy.Durability.Volatile, XCDR1)


def qos_attitude_reader(reliable=True):
    rel = (Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
           if reliable else Policy.Reliability.BestEffort)
    return Qos(rel, Policy.History.KeepAll, Policy.Durability.Volatile, XCDR1)


def qos_service(depth):
    return Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
               Policy.History.KeepLast(depth), Policy.Durability.Volatile, XCDR1)


ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------
def ros_name(name):
    name = str(name)
    if not name.startswith("/"):
        name = "/" + name
    return name.rstrip("/") or "/"


def topic_dds_name(topic):
    return "rt" + ros_name(topic)


def service_dds_names(service):
    s = ros_name(service)
    return "rq" + s + "Request", "rr" + s + "Reply"


def stamp_for_index(idx):
    return Time_(sec=idx // 1000000, nanosec=(idx % 1000000) * 1000)


def index_for_stamp(sec, nanosec):
    return sec * 1000000 + nanosec // 1000


def json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def take_valid(reader, n=512):
    """take() and drop invalid samples (dispose/unregister notifications)."""
    out = []
    for s in reader.take(N=n):
        info = getattr(s, "sample_info", None)
        if info is not None and info.valid_data:
            out.append(s)
    return out


class Entities:
    """Topic cache for one participant (a DDS topic name has exactly one type)."""

    def __init__(self, dp):
        self.dp = dp
        self.topics = {}

    def topic(self, dds_name, cls):
        t = self.topics.get(dds_name)
        if t is None:
            t = Topic(self.dp, dds_name, cls)
            self.topics[dds_name] = t
        elif t.data_type is not cls:
            raise ValueError("topic %s already used with type %s" % (dds_name, t.data_type.__name__))
        return t


def wait_writer_matched(writer, timeout_s):
    deadline = time.monotonic() + timeout_s
    while True:
        st = writer.get_publication_matched_status()
        if st.current_count > 0:
            return st
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


# --------------------------------------------------------------------------
# Attitude collector
# --------------------------------------------------------------------------
def attitude_to_dict(a):
    return {
        "sec": a.header.stamp.sec,
        "nanosec": a.header.stamp.nanosec,
        "frame_id": a.header.frame_id,
        "inclination": a.inclination,
        "toolface": a.toolface,
        "gravity": a.gravity,
        "inclination_sigma": a.inclination_sigma,
        "toolface_sigma": a.toolface_sigma,
        "band": a.band,
        "quadrant": a.quadrant,
        "stage": a.stage,
        "status": a.status,
        "calibration_id": a.calibration_id,
        "t": time.time(),
    }


class Collector:
    """A reader that takes everything in a background thread into a buffer."""

    def __init__(self, ents, dds_topic, cls, qos, convert):
        self.reader = DataReader(ents.dp, ents.topic(dds_topic, cls), qos=qos)
        self.convert = convert
        self.cond = threading.Condition()
        self.buf = []
        self.total = 0
        self.errors = 0
        self.stop = False
        self.rc = ReadCondition(self.reader, ANY_STATE)
        self.ws = WaitSet(ents.dp)
        self.ws.attach(self.rc)
        self.thread = threading.Thread(target=self._run, name="collect-" + dds_topic, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop:
            try:
                self.ws.wait(duration(milliseconds=50))
                while not self.stop:
                    samples = take_valid(self.reader)
                    if not samples:
                        break
                    conv = [self.convert(s) for s in samples]
                    with self.cond:
                        self.buf.extend(conv)
                        self.total += len(conv)
                        self.cond.notify_all()
            except Exception as e:  # keep collecting; report in stderr
                self.errors += 1
                if self.errors <= 5:
                    log("collector error:", repr(e))
                time.sleep(0.05)

    def collect(self, count, timeout_s):
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while len(self.buf) < count:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self.cond.wait(remaining)
            out, self.buf = self.buf, []
        return out

    def matched_publications(self):
        return len(self.reader.get_matched_publications())


# --------------------------------------------------------------------------
# Service client (rmw_cyclonedds mapping)
# --------------------------------------------------------------------------
class ServiceClient:
    def __init__(self, ents, service, req_cls, resp_cls):
        self.service = ros_name(service)
        rq, rr = service_dds_names(service)
        self.writer = DataWriter(ents.dp, ents.topic(rq, req_cls), qos=qos_service(10))
        self.reader = DataReader(ents.dp, ents.topic(rr, resp_cls), qos=qos_service(100))
        self.ws = WaitSet(ents.dp)
        self.rc = ReadCondition(self.reader, ANY_STATE)
        self.ws.attach(self.rc)
        self.guid = random.getrandbits(64) or 1
        self.seq = 0
        self.req_cls = req_cls
        self.settled = False

    def _matched(self):
        return (self.writer.get_publication_matched_status().current_count > 0
                and self.reader.get_subscription_matched_status().current_count > 0)

    def call(self, fields, timeout_s, resend_s=1.0):
        deadline = time.monotonic() + timeout_s
        while not self._matched():
            if time.monotonic() >= deadline:
                raise TimeoutError("service %s not available (request writer matched: %d, reply reader matched: %d)"
                                   % (self.service,
                                      self.writer.get_publication_matched_status().current_count,
                                      self.reader.get_subscription_matched_status().current_count))
            time.sleep(0.02)
        if not self.settled:
            # The server may not have matched our reply reader yet, even though
            # we see its writer: give discovery a moment before the first call.
            time.sleep(0.3)
            self.settled = True
        self.seq += 1
        seq = self.seq
        req = self.req_cls(guid=self.guid, seq=seq, **fields)
        take_valid(self.reader, 1000)  # drop stale replies
        attempts = 0
        while True:
            now = time.monotonic()
            if now >= deadline:
                raise TimeoutError("no reply from %s within %.1f s (%d request(s) sent)"
                                   % (self.service, timeout_s, attempts))
            self.writer.write(req)
            attempts += 1
            resend_at = min(now + resend_s, deadline)
            while True:
                for s in take_valid(self.reader, 100):
                    if s.guid == self.guid and s.seq == seq:
                        if attempts > 1:
                            log("%s: reply after %d attempts" % (self.service, attempts))
                        return s
                remaining = resend_at - time.monotonic()
                if remaining <= 0:
                    break
                self.ws.wait(duration(seconds=min(remaining, 0.1)))


# --------------------------------------------------------------------------
# Parameter conversion
# --------------------------------------------------------------------------
def pv_to_dict(v):
    return {
        "type": v.type,
        "bool": bool(v.bool_value),
        "integer": v.integer_value,
        "double": v.double_value,
        "string": v.string_value,
        "byte_array": list(v.byte_array_value),
        "bool_array": [bool(b) for b in v.bool_array_value],
        "integer_array": list(v.integer_array_value),
        "double_array": list(v.double_array_value),
        "string_array": list(v.string_array_value),
    }


def make_pv(ptype=PT_NOT_SET, **kw):
    return ParameterValue_(
        type=ptype,
        bool_value=bool(kw.get("bool", False)),
        integer_value=int(kw.get("integer", 0)),
        double_value=float(kw.get("double", 0.0)),
        string_value=str(kw.get("string", "")),
        byte_array_value=[int(x) for x in kw.get("byte_array", [])],
        bool_array_value=[bool(x) for x in kw.get("bool_array", [])],
        integer_array_value=[int(x) for x in kw.get("integer_array", [])],
        double_array_value=[float(x) for x in kw.get("double_array", [])],
        string_array_value=[str(x) for x in kw.get("string_array", [])],
    )


_VALUE_KEYS = [(PT_BOOL, "bool"), (PT_INTEGER, "integer"), (PT_DOUBLE, "double"), (PT_STRING, "string"),
               (PT_BYTE_ARRAY, "byte_array"), (PT_BOOL_ARRAY, "bool_array"),
               (PT_INTEGER_ARRAY, "integer_array"), (PT_DOUBLE_ARRAY, "double_array"),
               (PT_STRING_ARRAY, "string_array")]


def pv_from_json(p):
    """{"type":3,"double":0.5} -> ParameterValue_; "type" is inferred if absent."""
    ptype = p.get("type")
    if ptype is None:
        present = [t for t, k in _VALUE_KEYS if k in p]
        if len(present) != 1:
            raise ValueError("parameter %r: give 'type' or exactly one value field" % p.get("name"))
        ptype = present[0]
    ptype = int(ptype)
    if not 0 <= ptype <= 9:
        raise ValueError("parameter %r: bad type %r" % (p.get("name"), ptype))
    kw = {k: p[k] for _, k in _VALUE_KEYS if k in p}
    return make_pv(ptype, **kw)


# --------------------------------------------------------------------------
# The peer: command handlers
# --------------------------------------------------------------------------
class Peer:
    def __init__(self, dp):
        self.ents = Entities(dp)
        self.imu_writers = {}   # (dds topic, reliable) -> [writer, settled_total_count]
        self.collectors = {}    # dds topic -> Collector
        self.last_collector = None
        self.clients = {}       # (service, kind) -> ServiceClient

    def handle(self, cmd):
        if not isinstance(cmd, dict):
            raise ValueError("command must be a JSON object")
        name = cmd.get("cmd")
        fn = getattr(self, "cmd_" + str(name), None)
        if fn is None:
            raise ValueError("unknown cmd %r" % (name,))
        return fn(cmd)

    # -- publish_imu -------------------------------------------------------
    def _imu_writer(self, topic, reliable):
        key = (topic_dds_name(topic), bool(reliable))
        entry = self.imu_writers.get(key)
        if entry is None:
            w = DataWriter(self.ents.dp, self.ents.topic(key[0], Imu_), qos=qos_imu(reliable))
            entry = [w, 0]
            self.imu_writers[key] = entry
        return entry

    def cmd_publish_imu(self, c):
        topic = c.get("topic", "/imu/data_raw")
        samples = c.get("samples")
        if not isinstance(samples, list):
            raise ValueError("'samples' must be a list of [ax,ay,az]")
        acc = []
        for s in samples:
            if not isinstance(s, (list, tuple)) or len(s) != 3:
                raise ValueError("each sample must be [ax,ay,az], got %r" % (s,))
            # JSON has no NaN: null stands for a non-finite value (NaN).
            acc.append([math.nan if x is None else float(x) for x in s])
        gyro = c.get("gyro")
        if gyro is not None and len(gyro) != len(acc):
            raise ValueError("'gyro' must have as many entries as 'samples'")
        rate_hz = float(c.get("rate_hz", 1000))
        frame_id = str(c.get("frame_id", "imu"))
        reliable = bool(c.get("reliable", False))
        start_index = int(c.get("start_index", 0))
        match_timeout = float(c.get("match_timeout_s", 10))

        entry = self._imu_writer(topic, reliable)
        w = entry[0]
        st = wait_writer_matched(w, match_timeout)
        if st is None:
            return {"ok": False, "error": "no reader matched %s (%s) within %.1f s"
                    % (topic, "reliable" if reliable else "best effort", match_timeout)}
        if st.total_count > entry[1]:  # a reader (re)appeared since the last settle
            time.sleep(0.3)
            entry[1] = w.get_publication_matched_status().total_count

        ocov = [-1.0] + [0.0] * 8
        zero9 = [0.0] * 9
        lacov = [1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4]
        period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        t0 = time.monotonic()
        for k, a in enumerate(acc):
            g = gyro[k] if gyro is not None else (0.0, 0.0, 0.0)
            msg = Imu_(
                header=Header_(stamp=stamp_for_index(start_index + k), frame_id=frame_id),
                orientation=Quaternion_(x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=ocov,
                angular_velocity=Vector3_(x=float(g[0]), y=float(g[1]), z=float(g[2])),
                angular_velocity_covariance=zero9,
                linear_acceleration=Vector3_(x=a[0], y=a[1], z=a[2]),
                linear_acceleration_covariance=lacov,
            )
            if period:
                delay = t0 + k * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            w.write(msg)
        elapsed = time.monotonic() - t0
        reply = {"ok": True, "published": len(acc), "elapsed_s": round(elapsed, 4),
                 "matched": w.get_publication_matched_status().current_count}
        if reliable and acc:
            reply["acked"] = w.wait_for_acks(duration(seconds=float(c.get("ack_timeout_s", 5))))
        return reply

    # -- attitude ----------------------------------------------------------
    def cmd_subscribe_attitude(self, c):
        dds_topic = topic_dds_name(c.get("topic", "/attitude"))
        col = self.collectors.get(dds_topic)
        if col is None:
            col = Collector(self.ents, dds_topic, Attitude_,
                            qos_attitude_reader(bool(c.get("reliable", True))), attitude_to_dict)
            self.collectors[dds_topic] = col
        self.last_collector = col
        return {"ok": True}

    def cmd_stall_attitude(self, c):
        """{"cmd":"stall_attitude","topic":"/attitude"}: a reliable reader that
        holds one sample and never takes it, like a frozen subscriber: the
        writer's send window fills."""
        dds_topic = topic_dds_name(c.get("topic", "/attitude"))
        qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
                  Policy.History.KeepAll,
                  Policy.ResourceLimits(max_samples=1, max_instances=1, max_samples_per_instance=1),
                  Policy.Durability.Volatile, XCDR1)
        self.stalled = getattr(self, "stalled", [])
        self.stalled.append(DataReader(self.ents.dp, self.ents.topic(dds_topic, Attitude_), qos=qos))
        return {"ok": True}

    def cmd_collect_attitude(self, c):
        if "topic" in c:
            col = self.collectors.get(topic_dds_name(c["topic"]))
        else:
            col = self.last_collector
        if col is None:
            raise ValueError("collect_attitude before subscribe_attitude")
        count = int(c.get("count", 0))
        out = col.collect(count, float(c.get("timeout_s", 10)))
        return {"ok": True, "attitudes": out, "timed_out": len(out) < count,
                "matched": col.matched_publications()}

    def cmd_subscribe_imu(self, c):
        """{"cmd":"subscribe_imu","topic":"/imu/data_raw","reliable":true}: collects raw samples."""
        dds_topic = topic_dds_name(c.get("topic", "/imu/data_raw"))
        if dds_topic not in self.collectors:
            def conv(m):
                a = m.linear_acceleration
                return {"sec": m.header.stamp.sec, "nanosec": m.header.stamp.nanosec,
                        "accel": [a.x, a.y, a.z], "t": time.time()}
            self.collectors[dds_topic] = Collector(self.ents, dds_topic, Imu_,
                                                   qos_attitude_reader(bool(c.get("reliable", True))), conv)
        return {"ok": True}

    def cmd_collect_imu(self, c):
        """{"cmd":"collect_imu","count":N,"timeout_s":T}: the raw samples received so far."""
        col = self.collectors.get(topic_dds_name(c.get("topic", "/imu/data_raw")))
        if col is None:
            raise ValueError("collect_imu before subscribe_imu")
        return {"ok": True, "samples": col.collect(int(c.get("count", 0)), float(c.get("timeout_s", 1)))}

    def cmd_subscribe_diagnostics(self, c):
        """{"cmd":"subscribe_diagnostics"}: collects /diagnostics in the background."""
        dds_topic = topic_dds_name(c.get("topic", "/diagnostics"))
        if dds_topic not in self.collectors:
            self.collectors[dds_topic] = Collector(self.ents, dds_topic, DiagnosticArray_,
                                                   qos_attitude_reader(True), diagnostics_to_dict)
        return {"ok": True}

    def cmd_collect_diagnostics(self, c):
        """{"cmd":"collect_diagnostics","count":N,"timeout_s":T}: the arrays received so far."""
        col = self.collectors.get(topic_dds_name(c.get("topic", "/diagnostics")))
        if col is None:
            raise ValueError("collect_diagnostics before subscribe_diagnostics")
        out = col.collect(int(c.get("count", 1)), float(c.get("timeout_s", 10)))
        return {"ok": True, "diagnostics": out}

    # -- services ----------------------------------------------------------
    def _client(self, service, kind, req_cls, resp_cls):
        key = (ros_name(service), kind)
        cl = self.clients.get(key)
        if cl is None:
            cl = ServiceClient(self.ents, service, req_cls, resp_cls)
            self.clients[key] = cl
        return cl

    def cmd_call_trigger(self, c):
        service = c.get("service")
        if not service:
            raise ValueError("'service' required")
        cl = self._client(service, "trigger", TriggerRequestWire, TriggerResponseWire)
        timeout = float(c.get("timeout_s", 10))
        resend = float(c.get("resend_s", 1.0))
        r = cl.call({"structure_needs_at_least_one_member": 0}, timeout, resend_s=resend)
        return {"ok": True, "success": bool(r.success), "message": r.message, "t_reply": time.time()}

    def cmd_call_move_to(self, c):
        """{"cmd":"call_move_to","service":"/tiltcal_sim/move_to","inclination":rad,"toolface":rad,"timeout_s":T}
        The reply comes when the stand has arrived, so the request is not resent."""
        cl = self._client(c.get("service", "/tiltcal_sim/move_to"), "move_to", MoveToRequestWire, MoveToResponseWire)
        timeout = float(c.get("timeout_s", 30))
        r = cl.call({"inclination": float(c["inclination"]), "toolface": float(c["toolface"])}, timeout, resend_s=timeout)
        return {"ok": True, "success": bool(r.success), "message": r.message,
                "inclination": r.inclination, "toolface": r.toolface, "t_reply": time.time()}

    def cmd_call_record_station(self, c):
        """{"cmd":"call_record_station","service":"/tiltcal_tumble/record_station","inclination":rad,
        "toolface":rad,"settle_time":s,"sample_count":n,"duration":s,"timeout_s":T}
        Not resent either: a second request would be refused as a concurrent recording."""
        cl = self._client(c.get("service", "/tiltcal_tumble/record_station"), "record_station",
                          RecordStationRequestWire, RecordStationResponseWire)
        timeout = float(c.get("timeout_s", 30))
        num = lambda x: math.nan if x is None else float(x)  # JSON null stands for NaN
        fields = {"inclination": num(c["inclination"]), "toolface": num(c["toolface"]),
                  "settle_time": num(c.get("settle_time", 0.0)), "sample_count": int(c.get("sample_count", 0)),
                  "duration": num(c.get("duration", 0.0))}
        r = cl.call(fields, timeout, resend_s=timeout)
        return {"ok": True, "success": bool(r.success), "message": r.message, "station_id": r.station_id,
                "mean": list(r.mean), "spread": list(r.spread), "count": r.count}

    def cmd_get_parameters(self, c):
        node = ros_name(c.get("node", "/tiltcal_correct"))
        names = [str(n) for n in c.get("names", [])]
        cl = self._client(node + "/get_parameters", "get_parameters",
                          GetParametersRequestWire, GetParametersResponseWire)
        r = cl.call({"names": names}, float(c.get("timeout_s", 10)))
        return {"ok": True, "values": [pv_to_dict(v) for v in r.values]}

    def cmd_set_parameters(self, c):
        node = ros_name(c.get("node", "/tiltcal_correct"))
        params = []
        for p in c.get("parameters", []):
            if "name" not in p:
                raise ValueError("each parameter needs a 'name'")
            params.append(Parameter_(name=str(p["name"]), value=pv_from_json(p)))
        cl = self._client(node + "/set_parameters", "set_parameters",
                          SetParametersRequestWire, SetParametersResponseWire)
        r = cl.call({"parameters": params}, float(c.get("timeout_s", 10)))
        return {"ok": True, "results": [{"successful": bool(x.successful), "reason": x.reason}
                                        for x in r.results]}

    def cmd_ping(self, c):
        return {"ok": True}

    def cmd_quit(self, c):
        return {"ok": True, "_quit": True}

    def close(self):
        for col in self.collectors.values():
            col.stop = True
        for col in self.collectors.values():
            col.thread.join(timeout=1)


# --------------------------------------------------------------------------
# JSON-lines server
# --------------------------------------------------------------------------
def open_json_stdout():
    """Keep the real stdout for replies only; anything else printing to fd 1
    (Python or the C library) goes to stderr instead."""
    out = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return out


def delete_participant(dp):
    try:
        dp._delete(dp._ref)  # dds_delete: tells remote peers we are gone (no lease wait)
    except Exception as e:
        log("participant delete failed:", repr(e))


def _on_term(signum, frame):
    log("signal %d, exiting" % signum)
    _remove_config()
    os._exit(128 + signum)


def serve(domain):
    signal.signal(signal.SIGTERM, _on_term)
    signal.signal(signal.SIGINT, _on_term)
    out = open_json_stdout()
    dp = DomainParticipant(domain)
    peer = Peer(dp)
    log("ready: domain %d, CYCLONEDDS_URI=%s" % (domain, os.environ["CYCLONEDDS_URI"]))
    rc = 0
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        cmd = None
        try:
            cmd = json.loads(line)
            reply = peer.handle(cmd)
        except Exception as e:
            log("command failed:", line[:200], "\n" + traceback.format_exc())
            reply = {"ok": False, "error": "%s: %s" % (type(e).__name__, e)}
        quit_now = bool(reply.pop("_quit", False))
        if isinstance(cmd, dict) and "id" in cmd:
            reply["id"] = cmd["id"]
        out.write(json.dumps(json_safe(reply), allow_nan=False) + "\n")
        out.flush()
        if quit_now:
            break
    else:
        log("stdin EOF")
    peer.close()
    delete_participant(dp)
    out.flush()
    _remove_config()
    # Skip interpreter teardown (cyclonedds finalizers on already-deleted entities).
    os._exit(rc)


# --------------------------------------------------------------------------
# Self-test: fake tiltcal node (Cyclone mapping) on a second participant
# --------------------------------------------------------------------------
class FakeNode:
    """Listens on Imu, publishes an Attitude per sample, serves Trigger and the
    parameter services with the rmw_cyclonedds mapping.  The first request each
    server sees is dropped on purpose, to exercise the client's retry."""

    def __init__(self, dp, node="/tiltcal_correct", imu_topic="/imu/data_raw",
                 att_topic="/attitude", trigger="/tiltcal_correct/reload"):
        self.ents = Entities(dp)
        self.stop = False
        # A best-effort reader matches both kinds of writer but may drop samples from a
        # fast reliable one; a reliable reader matches only reliable writers.  Use both and
        # de-duplicate on (stamp, frame_id).
        imu_t = self.ents.topic(topic_dds_name(imu_topic), Imu_)
        self.imu_readers = [
            DataReader(dp, imu_t, qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepAll,
                                          Policy.Durability.Volatile, XCDR1)),
            DataReader(dp, imu_t, qos=Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
                                          Policy.History.KeepAll, Policy.Durability.Volatile, XCDR1)),
        ]
        self.seen_imu = set()
        self.att_writer = DataWriter(dp, self.ents.topic(topic_dds_name(att_topic), Attitude_),
                                     qos=Qos(Policy.Reliability.Reliable(max_blocking_time=duration(seconds=5)),
                                             Policy.History.KeepAll, Policy.Durability.Volatile, XCDR1))
        self.servers = []
        self.reset()
        self._add_server(trigger, TriggerRequestWire, TriggerResponseWire, self._on_trigger)
        self._add_server(node + "/get_parameters", GetParametersRequestWire, GetParametersResponseWire,
                         self._on_get)
        self._add_server(node + "/set_parameters", SetParametersRequestWire, SetParametersResponseWire,
                         self._on_set)
        self.ws = WaitSet(dp)
        self.rcs = [ReadCondition(r, ANY_STATE) for r in self.imu_readers]
        for rc in self.rcs:
            self.ws.attach(rc)
        for s in self.servers:
            self.ws.attach(s["rc"])
        self.thread = threading.Thread(target=self._run, name="fake-node", daemon=True)
        self.thread.start()

    def reset(self):
        """Back to the initial state (between self-test phases)."""
        self.lock = getattr(self, "lock", None) or threading.Lock()
        with self.lock:
            self.seen_imu = set()
            self.reloads = 0
            self.params = {"gravity_nominal": make_pv(PT_DOUBLE, double=9.80665),
                           "calibration_id": make_pv(PT_STRING, string="selftest-cal"),
                           "publish_raw": make_pv(PT_BOOL, bool=False),
                           "band_count": make_pv(PT_INTEGER, integer=6)}
            for s in self.servers:
                s["seen"] = 0

    def _add_server(self, service, req_cls, resp_cls, fn):
        rq, rr = service_dds_names(service)
        reader = DataReader(self.ents.dp, self.ents.topic(rq, req_cls), qos=qos_service(10))
        writer = DataWriter(self.ents.dp, self.ents.topic(rr, resp_cls), qos=qos_service(10))
        self.servers.append({"reader": reader, "writer": writer, "resp": resp_cls, "fn": fn,
                             "rc": ReadCondition(reader, ANY_STATE), "seen": 0})

    def _on_trigger(self, req):
        self.reloads += 1
        return {"success": True, "message": "reloaded #%d" % self.reloads}

    def _on_get(self, req):
        return {"values": [self.params.get(n, make_pv(PT_NOT_SET)) for n in req.names]}

    def _on_set(self, req):
        results = []
        for p in req.parameters:
            old = self.params.get(p.name)
            if old is None:
                results.append(SetParametersResult_(successful=False, reason="unknown parameter " + p.name))
            elif old.type != p.value.type:
                results.append(SetParametersResult_(successful=False, reason="type mismatch"))
            else:
                self.params[p.name] = p.value
                results.append(SetParametersResult_(successful=True, reason=""))
        return {"results": results}

    @staticmethod
    def attitude_for(imu):
        a = imu.linear_acceleration
        g = math.sqrt(a.x * a.x + a.y * a.y + a.z * a.z)
        inc = math.atan2(math.hypot(a.x, a.y), a.z)
        tf = math.atan2(-a.y, -a.x) % (2 * math.pi) if math.hypot(a.x, a.y) > 0 else 0.0
        return Attitude_(header=imu.header, inclination=inc, toolface=tf, gravity=g,
                         inclination_sigma=1e-3, toolface_sigma=2e-3, band=min(int(math.degrees(inc) // 15), 255),
                         quadrant=int(tf // (math.pi / 2)) % 4, stage=3, status=0, calibration_id="selftest-cal")

    def _run(self):
        while not self.stop:
            try:
                self.ws.wait(duration(milliseconds=50))
                with self.lock:
                    self._step()
            except Exception:
                log("fake node error:\n" + traceback.format_exc())
                time.sleep(0.05)

    def _step(self):
        for r in self.imu_readers:
            for imu in take_valid(r, 1000):
                key = (imu.header.stamp.sec, imu.header.stamp.nanosec, imu.header.frame_id)
                if key in self.seen_imu:
                    continue
                self.seen_imu.add(key)
                self.att_writer.write(self.attitude_for(imu))
        for s in self.servers:
            for req in take_valid(s["reader"], 100):
                s["seen"] += 1
                if s["seen"] == 1:
                    log("fake node: dropping first request on purpose (seq %d)" % req.seq)
                    continue
                resp = s["fn"](req)
                s["writer"].write(s["resp"](guid=req.guid, seq=req.seq, **resp))


class Check:
    def __init__(self):
        self.n = 0

    def __call__(self, cond, what):
        self.n += 1
        if not cond:
            raise AssertionError(what)
        log("  ok:", what)


def imu_samples(n, seed):
    rnd = random.Random(seed)
    out = []
    for _ in range(n):
        inc = math.radians(rnd.uniform(5, 85))
        tf = rnd.uniform(0, 2 * math.pi)
        g = 9.80665
        out.append([round(-g * math.sin(inc) * math.cos(tf), 6), round(-g * math.sin(inc) * math.sin(tf), 6),
                    round(g * math.cos(inc), 6)])
    return out


def verify_attitudes(check, atts, samples, start_index, frame_id, label, min_fraction=1.0):
    n = len(samples)
    idxs = [index_for_stamp(a["sec"], a["nanosec"]) - start_index for a in atts]
    check(all(0 <= i < n for i in idxs), "%s: every attitude stamp maps to a published sample index" % label)
    check(len(set(idxs)) == len(idxs), "%s: no duplicate attitudes" % label)
    need = int(math.ceil(min_fraction * n))
    check(len(atts) >= need, "%s: got %d/%d attitudes (need >= %d)" % (label, len(atts), n, need))
    bad = 0
    for a, i in zip(atts, idxs):
        exp = FakeNode.attitude_for(Imu_(
            header=Header_(stamp=stamp_for_index(start_index + i), frame_id=frame_id),
            orientation=Quaternion_(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=[0.0] * 9,
            angular_velocity=Vector3_(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=[0.0] * 9,
            linear_acceleration=Vector3_(x=samples[i][0], y=samples[i][1], z=samples[i][2]),
            linear_acceleration_covariance=[0.0] * 9))
        if (abs(a["inclination"] - exp.inclination) > 1e-12 or abs(a["toolface"] - exp.toolface) > 1e-12
                or abs(a["gravity"] - exp.gravity) > 1e-12 or a["frame_id"] != frame_id
                or a["quadrant"] != exp.quadrant or a["stage"] != 3 or a["calibration_id"] != "selftest-cal"):
            bad += 1
    check(bad == 0, "%s: attitude contents match the published samples" % label)
    if atts:
        check(idxs == sorted(idxs), "%s: attitudes arrive in publication order" % label)


def run_script(check, send, label):
    """The protocol steps, run through `send(cmd) -> reply` (in-process or JSON pipe)."""
    r = send({"cmd": "collect_attitude", "count": 1, "timeout_s": 0.1})
    check(r.get("ok") is False and "error" in r, "%s: collect before subscribe is an error reply" % label)
    r = send({"cmd": "no_such_cmd"})
    check(r.get("ok") is False, "%s: unknown command is an error reply" % label)
    r = send({"cmd": "subscribe_attitude", "topic": "/attitude"})
    check(r == {"ok": True}, "%s: subscribe_attitude -> %r" % (label, r))

    # best effort, 1000 Hz
    s1 = imu_samples(300, 1)
    t = time.monotonic()
    r = send({"cmd": "publish_imu", "topic": "/imu/data_raw", "samples": s1, "rate_hz": 1000,
              "frame_id": "imu", "reliable": False, "start_index": 0})
    check(r.get("ok") is True and r.get("published") == 300,
          "%s: publish_imu best effort -> published %s in %.2f s" % (label, r.get("published"), time.monotonic() - t))
    check(r.get("elapsed_s", 0) >= 0.29, "%s: 300 samples at 1000 Hz took %.3f s (paced)" % (label, r.get("elapsed_s", 0)))
    r = send({"cmd": "collect_attitude", "count": 300, "timeout_s": 10})
    check(r.get("ok") is True, "%s: collect_attitude ok" % label)
    verify_attitudes(check, r["attitudes"], s1, 0, "imu", label + " best-effort", min_fraction=0.95)

    # reliable, fast, stamps across a second boundary
    s2 = imu_samples(2000, 2)
    start = 1999000  # indices 1999000..2000999 -> sec 1 and 2
    r = send({"cmd": "publish_imu", "topic": "/imu/data_raw", "samples": s2, "rate_hz": 0,
              "frame_id": "imu_link", "reliable": True, "start_index": start})
    check(r.get("ok") is True and r.get("published") == 2000 and r.get("acked") is True,
          "%s: publish_imu reliable unpaced -> %r" % (label, {k: v for k, v in r.items() if k != "attitudes"}))
    r = send({"cmd": "collect_attitude", "count": 2000, "timeout_s": 15})
    atts = r.get("attitudes", [])
    verify_attitudes(check, atts, s2, start, "imu_link", label + " reliable")
    check(any(a["sec"] == 1 and a["nanosec"] == 999999000 for a in atts)
          and any(a["sec"] == 2 and a["nanosec"] == 0 for a in atts),
          "%s: stamp sec/nanosec split (index 1999999 -> 1.999999000, 2000000 -> 2.000000000)" % label)
    r = send({"cmd": "collect_attitude", "count": 1, "timeout_s": 0.3})
    check(r.get("ok") is True and r["attitudes"] == [] and r["timed_out"] is True,
          "%s: buffer cleared after collect" % label)

    # services (the fake server drops the first request of each service)
    t = time.monotonic()
    r = send({"cmd": "call_trigger", "service": "/tiltcal_correct/reload", "timeout_s": 10})
    check(r.get("ok") is True and r.get("success") is True and r.get("message", "").startswith("reloaded #"),
          "%s: call_trigger (with retry) -> %r in %.2f s" % (label, r, time.monotonic() - t))
    t = time.monotonic()
    r2 = send({"cmd": "call_trigger", "service": "/tiltcal_correct/reload", "timeout_s": 10})
    check(r2.get("ok") is True and r2.get("success") is True and r2["message"] != r["message"],
          "%s: second call_trigger -> %r in %.2f s" % (label, r2, time.monotonic() - t))
    r = send({"cmd": "get_parameters", "node": "/tiltcal_correct",
              "names": ["gravity_nominal", "calibration_id", "publish_raw", "band_count", "nope"], "timeout_s": 10})
    check(r.get("ok") is True and [v["type"] for v in r["values"]] == [3, 4, 1, 2, 0]
          and r["values"][0]["double"] == 9.80665 and r["values"][1]["string"] == "selftest-cal"
          and r["values"][2]["bool"] is False and r["values"][3]["integer"] == 6,
          "%s: get_parameters -> %r" % (label, [(v["type"], v["double"], v["string"]) for v in r.get("values", [])]))
    r = send({"cmd": "set_parameters", "node": "/tiltcal_correct", "timeout_s": 10,
              "parameters": [{"name": "gravity_nominal", "type": 3, "double": 9.81},
                             {"name": "calibration_id", "type": 4, "string": "cal-2"},
                             {"name": "publish_raw", "type": 1, "bool": True},
                             {"name": "band_count", "integer": 7},
                             {"name": "nope", "type": 3, "double": 1.0},
                             {"name": "band_count", "type": 3, "double": 1.0}]})
    check(r.get("ok") is True and [x["successful"] for x in r["results"]] == [True, True, True, True, False, False],
          "%s: set_parameters -> %r" % (label, r))
    r = send({"cmd": "get_parameters", "node": "/tiltcal_correct",
              "names": ["gravity_nominal", "calibration_id", "publish_raw", "band_count"]})
    check(r.get("ok") is True and r["values"][0]["double"] == 9.81 and r["values"][1]["string"] == "cal-2"
          and r["values"][2]["bool"] is True and r["values"][3]["integer"] == 7,
          "%s: get_parameters sees the new values" % label)
    t = time.monotonic()
    r = send({"cmd": "call_trigger", "service": "/no_such/service", "timeout_s": 1})
    check(r.get("ok") is False and "not available" in r.get("error", "") and time.monotonic() - t < 3,
          "%s: call to missing service times out -> %r" % (label, r.get("error")))
    r = send({"cmd": "publish_imu", "topic": "/nobody/listens", "samples": [[0, 0, 9.8]], "match_timeout_s": 0.5})
    check(r.get("ok") is False and "no reader matched" in r.get("error", ""),
          "%s: publish_imu without reader times out -> %r" % (label, r.get("error")))


class PipePeer:
    """Drive a child cyclone_peer.py through the JSON-lines protocol."""

    def __init__(self, domain):
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--domain", str(domain)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        self.lines = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def send_raw(self, text, timeout=40):
        self.proc.stdin.write(text)
        self.proc.stdin.flush()
        line = self.lines.get(timeout=timeout)
        if line is None:
            raise AssertionError("child peer closed stdout")
        return json.loads(line)

    def send(self, cmd):
        return self.send_raw(json.dumps(cmd) + "\n")


def selftest(domain):
    signal.signal(signal.SIGALRM, lambda *a: (log("selftest: time limit reached"), os._exit(3)))
    signal.alarm(150)
    check = Check()
    t0 = time.monotonic()
    child = None
    try:
        log("selftest: domain %d, config %s" % (domain, os.environ["CYCLONEDDS_URI"]))
        dp_node = DomainParticipant(domain)
        node = FakeNode(dp_node)

        # Phase 1: peer and fake node as two participants in this process.
        log("selftest phase 1: in-process (two participants)")
        dp_peer = DomainParticipant(domain)
        peer = Peer(dp_peer)

        def send_local(cmd):  # same path as serve(), minus the pipe
            try:
                r = peer.handle(json.loads(json.dumps(cmd)))
            except Exception as e:
                r = {"ok": False, "error": "%s: %s" % (type(e).__name__, e)}
            r.pop("_quit", None)
            return json.loads(json.dumps(json_safe(r), allow_nan=False))

        run_script(check, send_local, "in-process")
        peer.close()
        delete_participant(dp_peer)

        # Phase 2: a child peer process over loopback UDP, driven by JSON lines.
        log("selftest phase 2: child process over loopback, JSON-lines protocol")
        node.reset()
        child = PipePeer(domain)
        r = child.send_raw("\n" + json.dumps({"cmd": "ping", "id": 7}) + "\n")
        check(r == {"ok": True, "id": 7}, "json: blank line ignored, id echoed -> %r" % r)
        r = child.send_raw("this is not json\n")
        check(r.get("ok") is False and "error" in r, "json: malformed line -> error reply, peer keeps going")
        run_script(check, child.send, "json")
        r = child.send({"cmd": "quit"})
        check(r == {"ok": True}, "json: quit -> %r" % r)
        rc = child.proc.wait(timeout=10)
        check(rc == 0, "json: child exited with %d" % rc)

        # Phase 3: stdin EOF ends a peer cleanly.
        child = PipePeer(domain)
        r = child.send({"cmd": "ping"})
        child.proc.stdin.close()
        rc = child.proc.wait(timeout=10)
        check(r == {"ok": True} and rc == 0, "json: stdin EOF -> clean exit %d" % rc)
        child = None
    except Exception:
        log("selftest FAILED:\n" + traceback.format_exc())
        if child is not None and child.proc.poll() is None:
            child.proc.terminate()
            try:
                child.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                child.proc.kill()
        print("selftest FAILED", flush=True)
        _remove_config()
        os._exit(1)
    log("selftest: %d checks passed in %.1f s" % (check.n, time.monotonic() - t0))
    print("selftest ok", flush=True)
    _remove_config()
    os._exit(0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", nargs="?", choices=["serve", "selftest"], default="serve")
    ap.add_argument("--domain", type=int, default=None,
                    help="DDS domain id (default: $ROS_DOMAIN_ID, else 0)")
    args = ap.parse_args()
    domain = args.domain
    if domain is None:
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    if not 0 <= domain <= 232:
        ap.error("domain id must be 0..232")
    try:
        if args.mode == "selftest":
            selftest(domain)
        else:
            serve(domain)
    finally:
        _remove_config()


if __name__ == "__main__":
    main()
