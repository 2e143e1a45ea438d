"""persmon's JSON message schemas (carried in std_msgs/msg/String)."""

from .schemas import (
                      DEFAULT_LIMITS,
                      MESSAGES,
                      SCHEMA_VERSION,
                      Detection,
                      DetectionReport,
                      Instance,
                      LatencyReport,
                      Limits,
                      Message,
                      MessageError,
                      Plan,
                      RobotChain,
                      RobotWalk,
                      Status,
                      Token,
                      TruthEvent,
                      TruthEvents,
                      VertexLatency,
                      Visit,
                      Visits,
                      check_tree,
                      loads,
                      parse_any,
                      visit_list,
)

__all__ = ["DEFAULT_LIMITS", "MESSAGES", "SCHEMA_VERSION", "Detection", "DetectionReport", "Instance",
           "LatencyReport", "Limits", "Message", "MessageError", "Plan", "RobotChain", "RobotWalk", "Status", "Token",
           "TruthEvent", "TruthEvents", "VertexLatency", "Visit", "Visits", "check_tree", "loads", "parse_any",
           "visit_list"]
