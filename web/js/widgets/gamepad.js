/** The Gamepad API, read as driving: forward and turn in -1..1 from the first pad's left stick or d-pad. */

/** @returns {[number, number] | null} (forward, turn), or null when no gamepad is connected */
export function gamepadAxes() {
  const pads = typeof navigator.getGamepads === "function" ? navigator.getGamepads() : [];
  const pad = [...pads].find((p) => p && p.connected);
  if (!pad) return null;
  const pressed = (/** @type {number} */ i) => (pad.buttons[i]?.pressed ? 1 : 0);
  // standard mapping: stick up is negative; d-pad buttons 12 up, 13 down, 14 left, 15 right
  const forward = -(pad.axes[1] ?? 0) + pressed(12) - pressed(13);
  const turn = -(pad.axes[0] ?? 0) + pressed(14) - pressed(15);
  return [Math.max(-1, Math.min(1, forward)), Math.max(-1, Math.min(1, turn))];
}
