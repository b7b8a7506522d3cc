"""A PD controller of your own driving a ucm plant: holds the lattice's mass 51 at a set point.

Run the plant without ucm's controller, then this node on the domain the run prints
(docs/ros_graph.md, "Your own controller")::

    ucm run ex1_homogeneous --controller external --set control.law=none \\
        --set control.actuators=[51]
    ROS_DOMAIN_ID=<the run's> python examples/pd_controller.py [--ros-args -r __ns:=/NS]

Each state gets one control u = -kp (q51 - q_set) - kd v51 [N] with the state's header
(its stamp and the run id in frame_id). Only rclpy and the ROS messages: no ucm import.
"""

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState

MASS, Q_SET, KP, KD = 'm51', 0.5, 20.0, 6.0  # set point [m], gains [N/m], [N s/m]


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('pd_controller')
    # reliable, transient local, 100 deep: the plant and the recorder read the control so,
    # and get what they missed when they match late (docs/ros_graph.md)
    qos = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    control = node.create_publisher(JointState, 'lattice/control', qos)

    def answer(state: JointState) -> None:
        i = state.name.index(MASS)
        u = -KP * (state.position[i] - Q_SET) - KD * state.velocity[i]
        control.publish(JointState(header=state.header, name=[MASS], effort=[u]))

    node.create_subscription(JointState, 'lattice/state', answer, 10)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
