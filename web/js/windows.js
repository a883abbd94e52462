/**
 * Communication windows of a mission, as the contract defines them: per direction either
 * null (always open), `{"intervals": [[open_s, close_s], ...]}`, or
 * `{"period_s": P, "open_s": O, "offset_s": F}`; all seconds from the run's start.
 * Pure functions, so the page can show the state before (or without) the live link.
 */

/** @typedef {{intervals: number[][]} | {period_s: number, open_s: number, offset_s?: number} | null | undefined} Window */

/**
 * Whether a window is open `t` seconds after the run's start, and when that next changes.
 * @param {Window} window
 * @param {number} t seconds since the run started
 * @returns {{open: boolean, nextChange: number | null}} nextChange in seconds since the start
 */
export function windowState(window, t) {
  if (!window) return { open: true, nextChange: null };
  if ("intervals" in window) {
    for (const [open, close] of window.intervals) {
      if (t < open) return { open: false, nextChange: open };
      if (t < close) return { open: true, nextChange: close };
    }
    return { open: false, nextChange: null };
  }
  const period = window.period_s;
  const openFor = window.open_s;
  const offset = window.offset_s || 0;
  // open in [F + kP, F + kP + O) for k = 0, 1, ...: closed before the first opening
  if (t < offset) return { open: false, nextChange: offset };
  if (openFor >= period) return { open: true, nextChange: null };
  const phase = (t - offset) % period;
  return phase < openFor
    ? { open: true, nextChange: t + (openFor - phase) }
    : { open: false, nextChange: t + (period - phase) };
}

/** "always open", "open 60 s every 10 min from 2 min", "3 intervals". @param {Window} window @param {(s: number) => string} fmt */
export function describeWindow(window, fmt) {
  if (!window) return "always open";
  if ("intervals" in window) {
    const spans = window.intervals.map(([a, b]) => `${fmt(a)}–${fmt(b)}`);
    return spans.length <= 3 ? `open ${spans.join(", ")}` : `${spans.length} intervals`;
  }
  const from = window.offset_s ? ` from ${fmt(window.offset_s)}` : "";
  return `open ${fmt(window.open_s)} every ${fmt(window.period_s)}${from}`;
}

/**
 * Parse "0-60, 120-300" (seconds from the run's start) into intervals.
 * @param {string} text
 * @returns {number[][]}
 * @throws {Error} naming the part that is not "open-close"
 */
export function parseIntervals(text) {
  const intervals = [];
  for (const part of text.split(/[,;\n]+/).map((p) => p.trim()).filter(Boolean)) {
    const match = part.match(/^(\d+(?:\.\d+)?)\s*(?:-|–|to)\s*(\d+(?:\.\d+)?)$/);
    if (!match) throw new Error(`"${part}" is not of the form open-close, e.g. 0-60`);
    intervals.push([Number(match[1]), Number(match[2])]);
  }
  return intervals;
}
