"""paci_watchdog: predictive collision detection between a robot's plan and moving obstacles.

The core (model, plan, obstacles, paper, conservative, watchdog, scenario) imports neither rclpy
nor any message package; `ros` (node, decode, build, cdr) is the ROS side.
"""

__version__ = "0.1.0"
