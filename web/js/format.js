/** Formatting of times and durations for people. */

/**
 * A duration in words: 0.4 -> "0.4 s", 5 -> "5 s", 90 -> "1 min 30 s", 7260 -> "2 h 1 min".
 * @param {number} seconds
 */
export function formatDuration(seconds) {
  if (!Number.isFinite(seconds)) return "–";
  const sign = seconds < 0 ? "-" : "";
  let s = Math.abs(seconds);
  if (s < 10 && s % 1 !== 0) return `${sign}${s.toFixed(1)} s`;
  s = Math.round(s);
  if (s < 60) return `${sign}${s} s`;
  const days = Math.floor(s / 86400);
  const hours = Math.floor((s % 86400) / 3600);
  const minutes = Math.floor((s % 3600) / 60);
  const secs = s % 60;
  const parts = [];
  if (days) parts.push(`${days} d`);
  if (hours) parts.push(`${hours} h`);
  if (minutes && !days) parts.push(`${minutes} min`);
  if (secs && !days && !hours) parts.push(`${secs} s`);
  return sign + parts.join(" ");
}

/** ISO text, epoch milliseconds or a Date -> Date, or null. @param {string | number | Date | null | undefined} value */
export function toDate(value) {
  if (value === null || value === undefined || value === "") return null;
  const date = value instanceof Date ? value : new Date(value);
  return Number.isNaN(date.getTime()) ? null : date;
}

// one formatter for every call: toLocaleTimeString builds a new one each time (about 0.5 ms)
const CLOCK = new Intl.DateTimeFormat([], { hour: "2-digit", minute: "2-digit", second: "2-digit", hour12: false });

/** Local wall-clock time, "14:05:09". @param {string | number | Date | null | undefined} value */
export function formatClock(value) {
  const date = toDate(value);
  if (!date) return "–";
  return CLOCK.format(date);
}

/** Local date and time, "2026-12-13 14:05:09". @param {string | number | Date | null | undefined} value */
export function formatDateTime(value) {
  const date = toDate(value);
  if (!date) return "–";
  const pad = (/** @type {number} */ n) => String(n).padStart(2, "0");
  return (
    `${date.getFullYear()}-${pad(date.getMonth() + 1)}-${pad(date.getDate())} ` + formatClock(date)
  );
}

/**
 * How far away a due time is: "in 3.4 s", "now", "2 s late".
 * @param {number} dueMs epoch milliseconds
 * @param {number} nowMs epoch milliseconds
 */
export function countdown(dueMs, nowMs) {
  const left = (dueMs - nowMs) / 1000;
  if (Math.abs(left) < 0.05) return "now";
  return left > 0 ? `in ${formatDuration(left)}` : `${formatDuration(-left)} ago`;
}

/** "5 s" for a delay in seconds, "none" for zero. @param {number | null | undefined} seconds */
export function formatDelay(seconds) {
  if (seconds === null || seconds === undefined) return "–";
  return seconds === 0 ? "none" : formatDuration(seconds);
}

/** A rate for people: 950 bit/s, 64 kbit/s, 12 Mbit/s. @param {number} bps */
export function formatRate(bps) {
  if (!Number.isFinite(bps)) return "–";
  if (bps >= 1e9) return `${(bps / 1e9).toFixed(1)} Gbit/s`;
  if (bps >= 1e6) return `${(bps / 1e6).toFixed(1)} Mbit/s`;
  if (bps >= 1e3) return `${(bps / 1e3).toFixed(1)} kbit/s`;
  return `${Math.round(bps)} bit/s`;
}
