"""ROS 2 robots: the receiver's setpoints as `geometry_msgs/msg/Twist` on zenoh keys.

`Ros2Output` (output.py) is an `ActuatorOutput` that publishes each setpoint CDR-encoded
(twist.py, with rosbags) on the key zenoh-bridge-ros2dds or rmw_zenoh maps to a ROS 2 topic
(keys.py), so a stock ROS 2 base driver subscribed to `cmd_vel` moves the robot.
"""
