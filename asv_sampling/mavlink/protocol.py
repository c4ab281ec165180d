"""pymavlink set up for ArduPilot, and the ArduPilot Rover numbers the ground-station client speaks.

Why one module: ``MAVLINK20`` must be set before pymavlink's ``mavutil`` is first imported (MAVLink 2 from the
first byte: signing, extensions) and every client module must encode with the same dialect; importing
``mavlink`` from here guarantees both. The boat simulator keeps its own copy of these numbers on purpose: it is
the independent model of Rover the client is tested against.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")  # re-selects the v2 dialect if mavutil was imported earlier
mavlink = mavutil.mavlink

ROVER_MODES = {"MANUAL": 0, "ACRO": 1, "STEERING": 3, "HOLD": 4, "LOITER": 5, "FOLLOW": 6, "SIMPLE": 7,
               "DOCK": 8, "CIRCLE": 9, "AUTO": 10, "RTL": 11, "SMART_RTL": 12, "GUIDED": 15, "INITIALISING": 16}
MODE_NAMES = {v: k for k, v in ROVER_MODES.items()}
MODE_HOLD, MODE_GUIDED, MODE_INITIALISING = 4, 15, 16
POSITION_TYPE_MASK = 0x0DF8  # use x/y/z only: ignore velocity, acceleration, yaw and yaw rate
EKF_POS_HORIZ_ABS, EKF_CONST_POS_MODE, EKF_UNINITIALIZED = 16, 128, 1024
MSG_IDS = {"SYS_STATUS": 1, "GPS_RAW_INT": 24, "GLOBAL_POSITION_INT": 33, "NAV_CONTROLLER_OUTPUT": 62,
           "POSITION_TARGET_GLOBAL_INT": 87,
           "EKF_STATUS_REPORT": 193, "HOME_POSITION": 242}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}
SET_MODE_ACK = 11  # SET_MODE's message id: the command id ArduPilot puts in its COMMAND_ACK
