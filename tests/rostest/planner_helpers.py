"""Shared part of the planner rostests (planner_*_test.py): a move_base goal."""

from move_base_msgs.msg import MoveBaseGoal


def goal(x: float, y: float, frame: str = "map") -> MoveBaseGoal:
    """A move_base goal at (x, y) in ``frame``, facing +x (the planner ignores the heading)."""
    import rospy

    g = MoveBaseGoal()
    g.target_pose.header.frame_id = frame
    g.target_pose.header.stamp = rospy.Time.now()
    g.target_pose.pose.position.x = x
    g.target_pose.pose.position.y = y
    g.target_pose.pose.orientation.w = 1.0
    return g
