"""The rover script language: parse, check against limits, expand, preview, send.

program = parse_script(text, ScriptLimits())        # ScriptError(.issues) on any error
steps = program.expand()                            # [Step(index, line, operation)]
message = program.to_message("msg-1")               # marsyard_msgs/Script as JSON
path = preview(program, load_yard("mini"))          # [PreviewPoint], flagged
"""

from rover_agent.script.errors import ScriptError, ScriptIssue
from rover_agent.script.limits import LimitsError, ScriptLimits
from rover_agent.script.parser import parse_script, suggest
from rover_agent.script.preview import Pose, PreviewParams, PreviewPoint, first_problem, preview
from rover_agent.script.program import (
    Back,
    Capture,
    Face,
    Forward,
    Goto,
    Operation,
    Program,
    Repeat,
    Scan,
    Speed,
    Statement,
    Step,
    Turn,
    Wait,
)

__all__ = [
    "Back",
    "Capture",
    "Face",
    "Forward",
    "Goto",
    "LimitsError",
    "Operation",
    "Pose",
    "PreviewParams",
    "PreviewPoint",
    "Program",
    "Repeat",
    "Scan",
    "ScriptError",
    "ScriptIssue",
    "ScriptLimits",
    "Speed",
    "Statement",
    "Step",
    "Turn",
    "Wait",
    "first_problem",
    "parse_script",
    "preview",
    "suggest",
]
