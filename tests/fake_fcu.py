"""A flight controller as pymavlink (an independent MAVLink implementation) speaks it:
streams GPS_RAW_INT (5 Hz), ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT
(50 Hz) to pylonloc's fcu stage (its estimator's local origin 30 m south and 40 m west
of the map's, as a flight controller's is wherever it started), the GPS with a
realistic error (a slowly wandering bias of about 1 m and 0.3 m of noise per fix,
seeded; the estimator's GLOBAL_POSITION_INT has the true position), with garbage and a CRC-corrupted message among them, and collects the ODOMETRY
messages the stage sends back. Prints a JSON summary on stdout.

usage: fake_fcu.py STAGE_PORT SECONDS LAT LON ALT     (UDP datagrams to the stage)
       fake_fcu.py pty SECONDS LAT LON ALT            (a serial line: a pseudo-terminal
       whose device path is printed as the first line; streaming starts at a line on
       stdin, once the stage has opened it)
"""
import json
import math
import os
import random
import socket
import sys
import time
import tty

from pymavlink.dialects.v20 import common as mavlink2

seconds = float(sys.argv[2])
lat, lon, alt = (float(v) for v in sys.argv[3:6])

if sys.argv[1] == "pty":
    master, slave = os.openpty()
    # Raw, as a serial line is: no echo, no line editing. The slave stays open here
    # too, so nothing written before the stage opens it is lost.
    tty.setraw(slave)
    os.set_blocking(master, False)
    print(os.ttyname(slave), flush=True)
    sys.stdin.readline()

    def transmit(data):
        os.write(master, data)

    def receive():
        try:
            return os.read(master, 65536)
        except BlockingIOError:
            return None
else:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    stage = ("127.0.0.1", int(sys.argv[1]))

    def transmit(data):
        sock.sendto(data, stage)

    def receive():
        try:
            return sock.recvfrom(65536)[0]
        except BlockingIOError:
            return None


class Out:
    def __init__(self):
        self.buf = b""

    def write(self, data):
        self.buf += data


out = Out()
mav = mavlink2.MAVLink(out, srcSystem=1, srcComponent=1)
mav.robust_parsing = True


def send(msg):
    out.buf = b""
    msg.pack(mav)
    transmit(bytes(msg.get_msgbuf()))
    # As a flight controller does (pack alone leaves it): the stage counts gaps.
    mav.seq = (mav.seq + 1) % 256


received = []
parser = mavlink2.MAVLink(None)
parser.robust_parsing = True
start = time.time()
k = 0
# North 20 m, east 10 m of the origin (1 deg latitude = 111,195 m on the sphere
# pymavlink does not model; the stage uses WGS84, so the test allows 0.5 m).
M_PER_DEG = 111_195.0


def geodetic(north, east):
    return lat + north / M_PER_DEG, lon + east / (M_PER_DEG * math.cos(math.radians(lat)))


gps_lat, gps_lon = geodetic(20.0, 10.0)
# GPS error: a first-order Gauss-Markov bias (1 m, 60 s) and white noise (0.3 m).
rng = random.Random(7)
bias = [rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0)]
fixes = []
yaw_ned = math.radians(30.0)
while time.time() - start < seconds:
    t_ms = int((time.time() - start) * 1000)
    send(mav.attitude_encode(t_ms, 0.01, -0.02, yaw_ned, 0.0, 0.0, 0.0))
    # 20 m north and 10 m east of the map's origin is (50, 50) in the estimator's frame.
    send(mav.local_position_ned_encode(t_ms, 50.0, 50.0, -5.0, 0.0, 0.0, 0.0))
    send(mav.global_position_int_encode(
        t_ms, int(gps_lat * 1e7), int(gps_lon * 1e7), int((alt + 5.0) * 1000), 5000,
        0, 0, 0, int(math.degrees(yaw_ned) * 100)))
    if k % 10 == 0:
        dt, tau = 0.2, 60.0
        bias = [b * math.exp(-dt / tau) + rng.gauss(0.0, math.sqrt(1 - math.exp(-2 * dt / tau)))
                for b in bias]
        north, east = (20.0 + bias[0] + rng.gauss(0.0, 0.3), 10.0 + bias[1] + rng.gauss(0.0, 0.3))
        fixes.append((north, east))
        fix_lat, fix_lon = geodetic(north, east)
        send(mav.gps_raw_int_encode(
            t_ms * 1000, 3, round(fix_lat * 1e7), round(fix_lon * 1e7), int(alt * 1000),
            120, 180, 0, 0, 12, alt_ellipsoid=0, h_acc=1500, v_acc=2500))
    if k == 25:
        transmit(b"not mavlink at all")
        bad = bytearray(mav.attitude_encode(t_ms, 0, 0, 0, 0, 0, 0).pack(mav))
        bad[-1] ^= 0xFF  # CRC broken
        transmit(bytes(bad))
        mav.seq = (mav.seq + 1) % 256
    k += 1
    deadline = time.time() + 0.02
    while time.time() < deadline:
        data = receive()
        if not data:
            time.sleep(0.001)
            continue
        # One parser for the whole stream: a serial read may end inside a frame.
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "ODOMETRY":
                w, x, y, z = msg.q
                received.append({
                    "x": msg.x, "y": msg.y, "z": msg.z,
                    "yaw_deg": math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))),
                    "frame_id": msg.frame_id, "cov_x": msg.pose_covariance[0],
                    "cov_y": msg.pose_covariance[6],
                    "src": [parser.srcSystem if hasattr(parser, "srcSystem") else None],
                })
gps_mean = [sum(f[i] for f in fixes) / max(len(fixes), 1) for i in (0, 1)]
print(json.dumps({"odometry": len(received), "last": received[-1] if received else None,
                  "gps_fixes": len(fixes), "gps_mean_ned": gps_mean}))
