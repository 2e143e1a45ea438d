"""Topic names shared by every persmon node (no ROS import)."""

INSTANCE = "/persmon/instance"
PLAN = "/persmon/plan"
VISITS = "/persmon/visits"
LATENCY = "/persmon/latency"
DETECTIONS = "/persmon/detections"
DETECTION_REPORTS = "/persmon/detection_reports"  # detection_report, forwarded by the robots
TRUTH_EVENTS = "/persmon/truth/events"  # truth_events: the simulated world's ground truth, for evaluation
TOKEN = "/persmon/token"
TEAM = "/persmon/team"  # team: reactive strategies' messages between robots (visits, intentions, bids)
STATUS = "/persmon/status"
PARAMS = "/persmon/params"
CLOCK = "/clock"
# one topic per reporter (DDS liveliness is per writer): robot_<id> and monitor publish the
# simulated time they have processed (``status`` ``progress``)
PROGRESS = "/persmon/progress"


def progress_topic(name: str) -> str:
    """``/persmon/progress/<name>``, e.g. ``robot_3`` or ``monitor``."""
    return f"{PROGRESS}/{name}"


def sensed(robot: int) -> str:
    """Where robot ``robot``'s sensor publishes its ``detection_report`` messages (the world in simulation)."""
    return f"/robot_{int(robot)}/sensed"
