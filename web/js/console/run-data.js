/**
 * What a run's page starts from, asked for while its modules load (the router calls this
 * before it loads the run view's modules): the run, its mission and yard, its record and its live
 * link, already connecting (kept for an active run). Nothing waits for more than it needs:
 * the record and the link do not wait for the run; the mission and its yard wait for the run
 * only (the run names its mission's yard).
 */

import { get } from "../api.js";
import { Rosbridge, socketUrl } from "../rosbridge.js";

export const FIRST_CAMERA = "/camera/front/image/compressed";

/** @param {Promise<any>} promise a promise whose failure the page handles later */
const quiet = (promise) => (promise.catch(() => {}), promise);

/**
 * @param {number} runId
 * @returns {{run: Promise<any>, mission: Promise<any>, yard: Promise<any>, record: Promise<any>, socket: Promise<Rosbridge | null>, release: () => void, abandon: () => void}}
 */
export function loadRunData(runId) {
  const run = quiet(get(`/api/runs/${runId}`));
  const record = quiet(get(`/api/runs/${runId}/record`));
  const mission = quiet(run.then((r) => get(`/api/missions/${r.mission_id}`)));
  // the run names its mission's yard, so the yard is asked for beside the mission, not after
  // it; a team simulation (no rover) draws its yard on its own page
  const yardOf = (/** @type {any} */ r) => (r.yard_id != null ? Promise.resolve(r.yard_id) : mission.then((m) => m.yard_id));
  const yard = quiet(run.then((r) => (r.rover_id == null ? null : yardOf(r).then((id) => get(`/api/yards/${id}`)))));
  // the link opens at once, beside the run's own request (its handshake is the slowest
  // part of opening a console); closed again if the run turns out not to be live
  let link = /** @type {Rosbridge | null} */ (new Rosbridge(socketUrl(`/ws/runs/${runId}`)));
  link.connect();
  // the console's first camera, asked for at once: its first picture is on its way while the
  // page loads (the camera view takes it with `replay`); let go once the view has subscribed
  const early = [link.subscribe(FIRST_CAMERA, "sensor_msgs/CompressedImage", () => {})];
  const socket = run.then(
    (r) => {
      // a team simulation (no rover) opens its own link, on its own page
      if (link && (r.status !== "active" || r.rover_id == null)) (link.close(), (link = null));
      return link;
    },
    () => (link?.close(), (link = null)),
  );
  return {
    run, mission, yard, record, socket,
    /** The view has subscribed what it shows: the early subscriptions may go. */
    release() {
      early.splice(0).forEach((unsubscribe) => unsubscribe());
    },
    /** The page was left before it drew: close the link it opened. */
    abandon() {
      link?.close();
      link = null;
    },
  };
}
