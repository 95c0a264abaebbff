#!/usr/bin/env python3
"""Write the ROS 2 bag fixtures of `forcefuse import` with the third-party writer `rosbags`.

    forcefuse simulate --program calibration --seed 7 -o /tmp/cal.csv
    pip install rosbags==0.11.9
    python3 tools/make_bags.py /tmp/cal.csv tests/fixtures/bags

From a simulated calibration log (SPEC §8 CSV) it writes, into the output directory:

- `calibration_source.csv.zst`: the log's measured columns (the `true_` columns dropped),
  zstd-compressed: what the imported bags are compared with;
- `calibration_mcap/`: a rosbag2 (metadata.yaml + .mcap, zstd-compressed chunks);
- `calibration_sqlite3/`: the same topics as a rosbag2 in sqlite3 (metadata.yaml + .db3);
- `map.toml`: the topic map for both;
- `fixture.toml`: what the tests need to line the bags up with the source (the epoch time of
  the source's t = 0, the IMU's conversion), the rates and jitters, and the rosbags version.

Every topic samples the source's piecewise-linear interpolant (slerp for orientations) at its
own stamps: a rate of its own (250 Hz to 1 kHz), a phase offset of its own, and stamp jitter
(normal, clipped). The accelerometer `acc1` goes out as std_msgs/msg/Float64MultiArray (volts,
stamped by the receive time, no header), `acc2` as sensor_msgs/msg/Imu in m/s²: the source's
volts through a fixed affine conversion `a = (v - IMU_OFFSET_V) / IMU_V_PER_MPS2` (a driver's
scale and offset; `forcefuse calibrate` finds the rest). Every value is rounded to a
resolution (RESOLUTION: a sensor's counts, far below the noise); the commanded pose is not. The phase goes out once per change as
std_msgs/msg/String, received 0.2-1 ms after the change. The bag clock puts the source's
t = 0 at EPOCH_NS, a whole multiple of the 4 ms sample period, so the import's grid falls on
the source's samples.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
from backports import zstd
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

EPOCH_NS = 1_765_000_000_000_000_000  # 2025-12-06, a multiple of 4 ms
IMU_OFFSET_V = 2.5
IMU_V_PER_MPS2 = 0.1
SEED = 20261216
# Resolution (one count) of each measured signal as the topics carry it (the commanded pose is
# a controller's double, not rounded), a power of two as a sensor's counts times a binary scale: well below the noise (force 0.2 N, volts 3 mV, position 1 µm),
# and it leaves the low bytes of each double zero, so the bags compress.
RESOLUTION = {
    'force_n': 2.0 ** -10,
    'torque_nm': 2.0 ** -14,
    'position_m': 2.0 ** -27,
    'quaternion': 2.0 ** -30,
    'volt': 2.0 ** -18,
    'imu_mps2': 2.0 ** -14,
}


def quantize(x, lsb):
    return np.round(x / lsb) * lsb

# Per bag: topic, type, rate (Hz), phase offset (s), jitter std (s), frame.
TOPICS = {
    'calibration_mcap': {
        'wrench': ('/ft_sensor/wrench', 'geometry_msgs/msg/WrenchStamped', 1000.0, 0.00013, 20e-6, 'ft'),
        'pose': ('/tool_pose', 'geometry_msgs/msg/PoseStamped', 500.0, 0.00071, 60e-6, 'world'),
        'reference': ('/tool_pose_reference', 'geometry_msgs/msg/PoseStamped', 250.0, 0.0, 40e-6, 'world'),
        'acc1': ('/accel1', 'std_msgs/msg/Float64MultiArray', 400.0, 0.00117, 80e-6, ''),
        'acc2': ('/imu', 'sensor_msgs/msg/Imu', 250.0, 0.00193, 60e-6, 'imu'),
    },
    'calibration_sqlite3': {
        'wrench': ('/ft_sensor/wrench', 'geometry_msgs/msg/WrenchStamped', 500.0, 0.00031, 30e-6, 'ft'),
        'pose': ('/tool_pose', 'geometry_msgs/msg/PoseStamped', 250.0, 0.00211, 80e-6, 'world'),
        'reference': ('/tool_pose_reference', 'geometry_msgs/msg/PoseStamped', 250.0, 0.0, 40e-6, 'world'),
        'acc1': ('/accel1', 'std_msgs/msg/Float64MultiArray', 1000.0, 0.00043, 40e-6, ''),
        'acc2': ('/imu', 'sensor_msgs/msg/Imu', 250.0, 0.00097, 60e-6, 'imu'),
    },
}
PHASE_TOPIC = ('/forcefuse/phase', 'std_msgs/msg/String')


def read_source(path: Path):
    with path.open(newline='') as f:
        rows = list(csv.reader(f))
    header = [c.strip() for c in rows[0]]
    keep = [i for i, c in enumerate(header) if not c.startswith('true_')]
    names = [header[i] for i in keep]
    data = [[r[i].strip() for i in keep] for r in rows[1:]]
    return names, data


def stamps(rng, rate, offset, jitter, t_end):
    """Nominal times offset + i/rate inside [0, t_end], jittered (clipped at 3 sigma, and
    never reordered), as integer ns from the source's t = 0."""
    n = int(math.floor((t_end - offset) * rate)) + 1
    nominal = offset + np.arange(n) / rate
    j = np.clip(rng.normal(0.0, jitter, n), -3 * jitter, 3 * jitter)
    t = np.clip(nominal + j, 0.0, t_end)
    ns = np.round(t * 1e9).astype(np.int64)
    return np.maximum.accumulate(ns)


def interp(t_src, x, ns):
    """Piecewise-linear interpolant of columns x (rows at t_src) at times ns (int ns)."""
    t = ns.astype(np.float64) * 1e-9
    return np.stack([np.interp(t, t_src, x[:, c]) for c in range(x.shape[1])], axis=1)


def slerp_series(t_src, q, ns):
    """Slerp of the source's quaternions (w x y z, made sign-continuous) at times ns."""
    q = q.copy()
    for k in range(1, len(q)):
        if np.dot(q[k - 1], q[k]) < 0:
            q[k] = -q[k]
    t = ns.astype(np.float64) * 1e-9
    k = np.clip(np.searchsorted(t_src, t, side='right') - 1, 0, len(t_src) - 2)
    w = (t - t_src[k]) / (t_src[k + 1] - t_src[k])
    out = np.empty((len(t), 4))
    for i in range(len(t)):
        a, b, u = q[k[i]], q[k[i] + 1], min(max(w[i], 0.0), 1.0)
        # The angle between the unit 4-vectors, accurate for tiny angles (acos of the dot
        # product would lose everything below ~1e-8 and misplace the point along the arc).
        th = 2.0 * math.atan2(float(np.linalg.norm(a - b)), float(np.linalg.norm(a + b)))
        if th < 1e-12:
            r = a + (b - a) * u
        else:
            r = (math.sin((1 - u) * th) * a + math.sin(u * th) * b) / math.sin(th)
        out[i] = r / np.linalg.norm(r)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('source', type=Path, help='calibration log (CSV) from forcefuse simulate')
    ap.add_argument('out', type=Path, help='fixture directory (e.g. tests/fixtures/bags)')
    args = ap.parse_args()
    names, data = read_source(args.source)
    col = {n: i for i, n in enumerate(names)}
    num = [n for n in names if n != 'phase']
    x = np.array([[float(r[col[n]]) for n in num] for r in data])
    c = {n: i for i, n in enumerate(num)}
    t_src = x[:, c['t']]
    h = float(np.median(np.diff(t_src)))
    assert abs(h - 0.004) < 1e-9, f'the fixtures assume a 4 ms log, not {h}'
    t_end = t_src[-1]
    phases = [r[col['phase']] for r in data]

    args.out.mkdir(parents=True, exist_ok=True)
    # The source's measured columns, as read (exact text), compressed.
    text = io.StringIO()
    w = csv.writer(text, lineterminator='\n')
    w.writerow(names)
    w.writerows(data)
    (args.out / 'calibration_source.csv.zst').write_bytes(
        zstd.compress(text.getvalue().encode(), level=19))

    store = get_typestore(Stores.ROS2_HUMBLE)
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    Wrench = store.types['geometry_msgs/msg/Wrench']
    WrenchStamped = store.types['geometry_msgs/msg/WrenchStamped']
    Point = store.types['geometry_msgs/msg/Point']
    Quaternion = store.types['geometry_msgs/msg/Quaternion']
    Pose = store.types['geometry_msgs/msg/Pose']
    PoseStamped = store.types['geometry_msgs/msg/PoseStamped']
    Float64MultiArray = store.types['std_msgs/msg/Float64MultiArray']
    MultiArrayLayout = store.types['std_msgs/msg/MultiArrayLayout']
    MultiArrayDimension = store.types['std_msgs/msg/MultiArrayDimension']
    Imu = store.types['sensor_msgs/msg/Imu']
    String = store.types['std_msgs/msg/String']

    def header(ns: int, frame: str):
        e = EPOCH_NS + int(ns)
        return Header(stamp=Time(sec=e // 1_000_000_000, nanosec=e % 1_000_000_000), frame_id=frame)

    def bag_messages(topics, rng):
        """Every message of one bag: (receive ns from t = 0, topic, type, CDR), in receive order."""
        messages = []

        def cols(*ns):
            return x[:, [c[n] for n in ns]]

        # wrench
        topic, ty, rate, off, jit, frame = topics['wrench']
        s = stamps(rng, rate, off, jit, t_end)
        f = quantize(interp(t_src, cols('fx', 'fy', 'fz'), s), RESOLUTION['force_n'])
        tq = interp(t_src, cols('tx', 'ty', 'tz'), s) if 'tx' in c else np.zeros_like(f)
        tq = quantize(tq, RESOLUTION['torque_nm'])
        for k in range(len(s)):
            m = WrenchStamped(header=header(s[k], frame), wrench=Wrench(
                force=Vector3(x=f[k, 0], y=f[k, 1], z=f[k, 2]),
                torque=Vector3(x=tq[k, 0], y=tq[k, 1], z=tq[k, 2])))
            messages.append((s[k], topic, ty, store.serialize_cdr(m, ty)))
        # poses
        for key, pcols, qcols in (('pose', ('p_x', 'p_y', 'p_z'), ('qw', 'qx', 'qy', 'qz')),
                                  ('reference', ('pref_x', 'pref_y', 'pref_z'),
                                   ('qref_w', 'qref_x', 'qref_y', 'qref_z'))):
            topic, ty, rate, off, jit, frame = topics[key]
            s = stamps(rng, rate, off, jit, t_end)
            p = interp(t_src, cols(*pcols), s)
            q = slerp_series(t_src, cols(*qcols), s)
            if key == 'pose':  # a measurement: counts; the reference is a command, exact
                p = quantize(p, RESOLUTION['position_m'])
                q = quantize(q, RESOLUTION['quaternion'])
            for k in range(len(s)):
                m = PoseStamped(header=header(s[k], frame), pose=Pose(
                    position=Point(x=p[k, 0], y=p[k, 1], z=p[k, 2]),
                    orientation=Quaternion(x=q[k, 1], y=q[k, 2], z=q[k, 3], w=q[k, 0])))
                messages.append((s[k], topic, ty, store.serialize_cdr(m, ty)))
        # acc1: Float64MultiArray of volts, no header: the receive time is its time.
        topic, ty, rate, off, jit, frame = topics['acc1']
        s = stamps(rng, rate, off, jit, t_end)
        a = quantize(interp(t_src, cols('acc1_x', 'acc1_y', 'acc1_z'), s), RESOLUTION['volt'])
        layout = MultiArrayLayout(dim=[MultiArrayDimension(label='xyz', size=3, stride=3)], data_offset=0)
        for k in range(len(s)):
            m = Float64MultiArray(layout=layout, data=np.array(a[k], dtype=np.float64))
            messages.append((s[k], topic, ty, store.serialize_cdr(m, ty)))
        # acc2: Imu in m/s², stamped in its header, received 0.1-0.5 ms later.
        topic, ty, rate, off, jit, frame = topics['acc2']
        s = stamps(rng, rate, off, jit, t_end)
        v = interp(t_src, cols('acc2_x', 'acc2_y', 'acc2_z'), s)
        acc = quantize((v - IMU_OFFSET_V) / IMU_V_PER_MPS2, RESOLUTION['imu_mps2'])
        zero9 = np.zeros(9)
        unknown = np.zeros(9)
        unknown[0] = -1.0  # orientation not estimated (REP 145)
        latency = np.round(rng.uniform(0.1e-3, 0.5e-3, len(s)) * 1e9).astype(np.int64)
        for k in range(len(s)):
            m = Imu(header=header(s[k], frame),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=unknown,
                    angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                    angular_velocity_covariance=zero9,
                    linear_acceleration=Vector3(x=acc[k, 0], y=acc[k, 1], z=acc[k, 2]),
                    linear_acceleration_covariance=zero9)
            messages.append((s[k] + latency[k], topic, ty, store.serialize_cdr(m, ty)))
        # phase: once per change, received 0.2-1 ms after it.
        topic, ty = PHASE_TOPIC
        for k, name in enumerate(phases):
            if k == 0 or name != phases[k - 1]:
                ns = int(round(t_src[k] * 1e9)) + int(rng.uniform(0.2e-3, 1e-3) * 1e9)
                messages.append((ns, topic, ty, store.serialize_cdr(String(data=name), ty)))
        # The bag stores messages in receive order; messages with a header are received 0.05-0.3 ms
        # after their stamp.
        rx = []
        for ns, topic, ty, data in messages:
            if ty in ('std_msgs/msg/Float64MultiArray', 'std_msgs/msg/String', 'sensor_msgs/msg/Imu'):
                rx.append((ns, topic, ty, data))
            else:
                rx.append((ns + int(rng.uniform(0.05e-3, 0.3e-3) * 1e9), topic, ty, data))
        rx.sort(key=lambda m: m[0])
        return rx

    rng = np.random.default_rng(SEED)
    for name, plugin in (('calibration_mcap', StoragePlugin.MCAP),
                         ('calibration_sqlite3', StoragePlugin.SQLITE3)):
        topics = TOPICS[name]
        rx = bag_messages(topics, rng)
        path = args.out / name
        if path.exists():
            for p in sorted(path.iterdir()):
                p.unlink()
            path.rmdir()
        writer = Writer(path, version=9, storage_plugin=plugin)
        # MCAP: zstd-compressed chunks; sqlite3: the whole file zstd-compressed (rosbag2's
        # `--compression-mode file`), which keeps the fixtures small.
        writer.set_compression(
            CompressionMode.STORAGE if plugin == StoragePlugin.MCAP else CompressionMode.FILE,
            CompressionFormat.ZSTD)
        with writer:
            conns = {}
            for topic, ty, *_ in list(topics.values()) + [PHASE_TOPIC]:
                conns[topic] = writer.add_connection(topic, ty, typestore=store)
            for ns, topic, ty, data in rx:
                writer.write(conns[topic], EPOCH_NS + int(ns), data)

    (args.out / 'map.toml').write_text(f'''# Topic map of the fixture bags (tools/make_bags.py).
sample_period_s = 0.004
[wrench]
topic = "{TOPICS['calibration_mcap']['wrench'][0]}"
[pose]
topic = "{TOPICS['calibration_mcap']['pose'][0]}"
[reference]
topic = "{TOPICS['calibration_mcap']['reference'][0]}"
[[accelerometer]]
topic = "{TOPICS['calibration_mcap']['acc1'][0]}"
[[accelerometer]]
topic = "{TOPICS['calibration_mcap']['acc2'][0]}"
[phase]
topic = "{PHASE_TOPIC[0]}"
''')
    rates = '\n'.join(
        f'[{bag}]\n' + '\n'.join(
            f'{k} = {{ topic = "{v[0]}", type = "{v[1]}", rate_hz = {v[2]}, offset_s = {v[3]}, '
            f'jitter_std_s = {v[4]} }}' for k, v in topics.items())
        for bag, topics in TOPICS.items())
    (args.out / 'fixture.toml').write_text(f'''# Written by tools/make_bags.py; read by tests/integration/bag_import.rs.
rosbags_version = "{version('rosbags')}"
source = "calibration_source.csv.zst"
seed = {SEED}
# Bag time of the source's t = 0, ns since the epoch.
epoch_ns = {EPOCH_NS}
# acc2 (sensor_msgs/msg/Imu) carries (v - imu_offset_v) / imu_v_per_mps2.
imu_offset_v = {IMU_OFFSET_V}
imu_v_per_mps2 = {IMU_V_PER_MPS2}
# One count of each signal as the topics carry it.
[resolution]
{chr(10).join(f"{k} = {v!r}" for k, v in RESOLUTION.items())}
{rates}
''')
    for p in sorted(args.out.rglob('*')):
        if p.is_file():
            print(f'{p}: {p.stat().st_size} bytes', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
