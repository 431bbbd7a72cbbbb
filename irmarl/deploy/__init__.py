"""Deployment loop: run a grid policy on real (or simulated) TurtleBot3s from their poses.

Pieces, each usable on its own:

- :mod:`irmarl.deploy.messages`: ``geometry_msgs``-shaped dataclasses (:class:`Twist`,
  :class:`Vector3`, :class:`Pose2D`) and the JSON wire format (seq numbers, stamps).
- :mod:`irmarl.deploy.runtime`: :class:`GridRuntime` (poses -> cells -> observations ->
  policy -> targets, the envs' step pipeline :mod:`irmarl.games.step` ->
  :func:`irmarl.physics.controller.pursuit` -> Twist per robot, every control tick) and :class:`DeploymentLoop` (runtime + transport,
  lockstep or fixed rate).
- :mod:`irmarl.deploy.transport`: the transport-neutral :class:`Transport` and
  :class:`UdpTransport` (JSON over UDP, no ROS needed).
- :mod:`irmarl.deploy.sim_robot`: the physics backend serving the robots over UDP.
- :mod:`irmarl.deploy.e2e`: :func:`deploy_sim`, the same policy in the env and deployed, compared.

Wrapping it in a ROS 2 node (rclpy), one node for the team::

    class RosTransport(Transport):
        def __init__(self, node, num_robots):
            self.pubs = [node.create_publisher(geometry_msgs.msg.Twist, f"/robot_{i}/cmd_vel", 10)
                         for i in range(num_robots)]
            self.inbox = []
            for i in range(num_robots):   # nav_msgs/Odometry (or a mocap PoseStamped topic)
                node.create_subscription(nav_msgs.msg.Odometry, f"/robot_{i}/odom",
                                         lambda msg, i=i: self.inbox.append(to_report(i, msg)), 10)
        def send(self, commands):
            for c in commands:
                msg = geometry_msgs.msg.Twist()
                msg.linear.x, msg.angular.z = c.twist.linear.x, c.twist.angular.z
                self.pubs[c.robot].publish(msg)
        def poll(self, timeout):
            reports, self.inbox = self.inbox, []
            return reports

    # to_report(i, odom): PoseReport(i, seq=a per-robot counter, stamp=header.stamp in s,
    #   Pose2D(p.position.x, p.position.y, yaw_from_quat([q.w, q.x, q.y, q.z]))), with the
    #   odometry frame aligned to the arena frame of irmarl.physics.geometry (origin at the arena centre).

    runtime = GridRuntime(OnnxPolicy("policy.onnx"), config, item_cells)   # irmarl.deploy.export
    loop = DeploymentLoop(runtime, RosTransport(node, n), rate_hz=20.0)    # 1 / (timestep * substeps)
    # run loop.run() in a thread next to rclpy.spin(node), or call runtime.command(poses) from a
    # 20 Hz node.create_timer callback and publish the twists directly.

The TurtleBot3 base (``turtlebot3_bringup``) turns each ``cmd_vel`` Twist into wheel speeds
itself, as :class:`~irmarl.deploy.sim_robot.SimRobotServer` does with the diff-drive kinematics.
"""

from irmarl.deploy.messages import Pose2D, PoseReport, Twist, TwistCommand, Vector3
from irmarl.deploy.runtime import DeploymentLoop, DeploymentTimeout, EpisodeLog, GridRuntime, NearestItemPolicy
from irmarl.deploy.transport import Transport, UdpTransport

__all__ = ["DeploymentLoop", "DeploymentTimeout", "EpisodeLog", "GridRuntime", "NearestItemPolicy", "Pose2D",
           "PoseReport", "Transport", "Twist", "TwistCommand", "UdpTransport", "Vector3"]
