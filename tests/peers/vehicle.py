"""A vehicle written with pymavlink, standing in for ArduSub to check what AquaBot's MAVLink
robot sends, field by field. It sends to the robot's listening port as a BlueROV2 sends to its
topside (HEARTBEAT as a submarine, ATTITUDE, VFR_HUD, SERVO_OUTPUT_RAW), answers arming and mode
commands with ACKs, and records every HEARTBEAT and MANUAL_CONTROL from the ground station.
With `--silent-after S` it stops sending telemetry after S seconds (a cut link) but keeps
listening; with `--signing-key HEX` it signs what it sends and takes only signed messages. Prints one JSON object when it has run `seconds`."""
import argparse
import json
import os
import time

os.environ["MAVLINK20"] = "1"  # MAVLink 2: MANUAL_CONTROL's s/t and SERVO_OUTPUT_RAW's servo9-16
from pymavlink import mavutil  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("connect")
ap.add_argument("seconds", type=float)
ap.add_argument("--silent-after", type=float, default=None)
ap.add_argument("--signing-key", default=None, help="MAVLink 2 signing: the 32-byte key as hex; unsigned messages are refused")
args = ap.parse_args()

v = mavutil.mavlink_connection(args.connect, source_system=1, source_component=1, dialect="ardupilotmega")
if args.signing_key:
    v.setup_signing(bytes.fromhex(args.signing_key), sign_outgoing=True, allow_unsigned_callback=None)
armed, mode = False, 0
gcs_heartbeats, manual = [], []
acks = []
t0 = time.time()
next_hb = next_att = 0.0
while time.time() - t0 < args.seconds:
    now = time.time()
    talking = args.silent_after is None or now - t0 < args.silent_after
    if talking and now >= next_hb:
        base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        v.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SUBMARINE, mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, 4)
        next_hb = now + 1.0
    if talking and now >= next_att:
        ms = int((now - t0) * 1000)
        v.mav.attitude_send(ms, 0.01, 0.02, 0.5, 0, 0, 0)
        v.mav.vfr_hud_send(0, 0, 0, 0, -1.5, 0)
        v.mav.servo_output_raw_send(ms * 1000, 0, *([1500] * 8), *([1700] + [1500] * 7))
        next_att = now + 0.02
    m = v.recv_match(blocking=True, timeout=0.005)
    if m is None:
        continue
    kind, src = m.get_type(), m.get_srcSystem()
    t = time.time() - t0
    if kind == "HEARTBEAT":
        gcs_heartbeats.append({"t": t, "sysid": src, "type": m.type})
    elif kind == "MANUAL_CONTROL":
        manual.append({"t": t, "sysid": src, "target": m.target, "x": m.x, "y": m.y, "z": m.z, "r": m.r,
                       "s": m.s, "t_roll": m.t, "buttons": m.buttons, "ext": m.enabled_extensions})
    elif kind == "COMMAND_LONG":
        if m.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            armed = m.param1 > 0.5
        elif m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE:
            mode = int(m.param2)
        acks.append({"t": t, "command": m.command, "param1": m.param1, "param2": m.param2})
        if talking:
            v.mav.command_ack_send(m.command, mavutil.mavlink.MAV_RESULT_ACCEPTED)
            base = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            v.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SUBMARINE, mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, 4)
signing = None
if args.signing_key:
    g = v.mav.signing
    signing = {"good": g.goodsig_count, "bad": g.badsig_count, "unsigned": g.unsigned_count, "rejected": g.reject_count}
print(json.dumps({"gcs_heartbeats": gcs_heartbeats, "manual": manual, "commands": acks, "armed_at_end": armed,
                  "signing": signing}))
