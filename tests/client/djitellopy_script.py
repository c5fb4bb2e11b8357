"""A djitellopy 2.5 script, unchanged but for its import line (the router and the drone come from the
environment: TELLO_TWIN_ZENOH, TELLO_TWIN_HOSTS). It prints one `name=value` line per reading."""

import time

from tello_twin.djitellopy import Tello, TelloException  # was: from djitellopy import Tello, TelloException

tello = Tello()
tello.connect()
print(f"battery={tello.get_battery()}")
print(f"query_battery={tello.query_battery()}")
tello.takeoff()
print(f"height={tello.get_height()}")
tello.move_forward(50)
tello.move_left(30)
tello.rotate_clockwise(90)
tello.rotate_counter_clockwise(45)
tello.move_up(30)
tello.set_speed(50)
print(f"query_speed={tello.query_speed()}")
tello.go_xyz_speed(40, 0, 0, 40)
tello.send_rc_control(0, 20, 0, 0)
time.sleep(0.5)
tello.send_rc_control(0, 0, 0, 0)
print(f"yaw={tello.get_yaw()}")
print(f"sdk={tello.query_sdk_version()}")
print(f"sn={tello.query_serial_number()}")
print(f"flight_time={tello.get_flight_time()}")
print(f"temperature={tello.get_temperature()}")
print(f"attitude={tello.query_attitude()}")
try:
    tello.get_frame_read()
except TelloException as exc:
    print(f"no_stream={exc}")
tello.streamon()
frame = tello.get_frame_read().frame
print(f"frame_shape={list(frame.shape)}")
print(f"frame_std={frame.std():.1f}")
tello.streamoff()
tello.move_back(20)
tello.land()
print(f"landed_height={tello.get_height()}")
tello.end()
