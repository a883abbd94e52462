/**
 * Watches a live run's status on the server, so that a stop or an end made elsewhere (the
 * teacher's emergency stop, the driver's other tab) shows on this page within a second or two.
 */

import { get } from "../api.js";

const PERIOD_MS = 1000;

/**
 * Calls `onOver(run)` once when the run is no longer active; returns the function that stops
 * watching. A failed check (the server busy, the network away) is tried again next period.
 * @param {number} runId
 * @param {(run: any) => void} onOver
 */
export function watchRunStatus(runId, onOver) {
  let stopped = false;
  let timer = 0;
  const check = async () => {
    if (stopped || document.hidden) return schedule();
    try {
      const run = await get(`/api/runs/${runId}`);
      if (!stopped && run.status !== "active") {
        stopped = true;
        onOver(run);
        return;
      }
    } catch {
      // tried again next period; the link banner tells of a lost connection
    }
    schedule();
  };
  const schedule = () => {
    if (!stopped) timer = window.setTimeout(check, PERIOD_MS);
  };
  schedule();
  return () => {
    stopped = true;
    window.clearTimeout(timer);
  };
}
