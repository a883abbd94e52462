# A script for the rover: its id, its text and the text's expansion into steps.
string id
string text
ScriptStep[] steps
# 0..100 (default 50); a priority-100 script preempts what runs
uint8 priority
# what becomes of the scripts it preempts: "resume" them when it is done, or "cancel" them
string preempt
