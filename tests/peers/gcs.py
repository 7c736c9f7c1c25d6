"""A ground station written with pymavlink (an independent MAVLink implementation), driving
`aquabot sim serve` as a pilot's topside drives ArduSub: it listens where the vehicle sends,
waits for the vehicle's HEARTBEAT, sets MANUAL mode and arms (checking each ACK), then holds
the sticks (heave down and yaw right) and checks that ATTITUDE and depth follow. Prints one JSON
object with what it saw; exits non-zero on a protocol failure."""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"  # MAVLink 2: MANUAL_CONTROL's s/t and SERVO_OUTPUT_RAW's servo9-16
from pymavlink import mavutil  # noqa: E402

listen, seconds = sys.argv[1], float(sys.argv[2])
gcs = mavutil.mavlink_connection(listen, source_system=255, source_component=190, dialect="ardupilotmega")
out = {}
hb = gcs.wait_heartbeat(timeout=20)
if hb is None:
    sys.exit("no HEARTBEAT from the vehicle")
out["vehicle_type"] = hb.type
out["autopilot"] = hb.autopilot
target = gcs.target_system


def command(cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(target, 1, cmd, 0, *p)
    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
    if ack is None or ack.command != cmd:
        sys.exit(f"no ACK for command {cmd}")
    return ack.result


out["mode_ack"] = command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 19)
out["arm_ack"] = command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def newest(kind, timeout=2.0):
    msg = gcs.recv_match(type=kind, blocking=True, timeout=timeout)
    if msg is None:
        sys.exit(f"no {kind}")
    return msg


def settle(kind):
    """The newest message of a kind after draining what queued up."""
    msg = newest(kind)
    while True:
        m = gcs.recv_match(type=kind, blocking=False)
        if m is None:
            return msg
        msg = m


start_att, start_hud = settle("ATTITUDE"), settle("VFR_HUD")
armed_seen = False
end = time.time() + seconds
next_hb = 0.0
counts = {"ATTITUDE": 0, "VFR_HUD": 0, "SCALED_PRESSURE2": 0, "SERVO_OUTPUT_RAW": 0}
t0 = time.time()
while time.time() < end:
    if time.time() >= next_hb:
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        next_hb = time.time() + 1.0
    # z below 500 is down; r > 0 turns right (clockwise seen from above).
    gcs.mav.manual_control_send(target, 0, 0, 250, 400, 0)
    deadline = time.time() + 0.02
    while time.time() < deadline:
        m = gcs.recv_match(blocking=True, timeout=0.005)
        if m is None:
            continue
        kind = m.get_type()
        if kind in counts:
            counts[kind] += 1
        if kind == "HEARTBEAT" and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            armed_seen = True
elapsed = time.time() - t0
end_att, end_hud = settle("ATTITUDE"), settle("VFR_HUD")
out["armed_seen"] = armed_seen
out["depth_start_m"] = -start_hud.alt
out["depth_end_m"] = -end_hud.alt
out["yaw_start_rad"] = start_att.yaw
out["yaw_end_rad"] = end_att.yaw
out["rates_hz"] = {k: v / elapsed for k, v in counts.items()}
out["disarm_ack"] = command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
print(json.dumps(out))
