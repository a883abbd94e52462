/**
 * The pictures a run's script takes, as they come down: a picture is shown when its `capture`
 * event arrives (through the mission's delay and windows, like any downlink message), from the
 * server's store (`GET /api/runs/{id}/pictures`, which holds back what has not reached this
 * viewer yet). A picture the server has not finished keeping is asked for again, a few times.
 */

import { get } from "../api.js";

const RETRIES = 6; // 0.5 s, 1 s, 2 s ... 16 s after the event

/**
 * @param {{runId: number, show: (picture: any) => void}} args
 */
export function picturesFeed({ runId, show }) {
  /** capture keys (`command_id:step`) whose event came but whose picture has not */
  const waiting = new Set();
  let timer = 0;
  let tries = 0;
  let asking = false;

  async function refresh() {
    if (asking) return;
    asking = true;
    try {
      const answer = await get(`/api/runs/${runId}/pictures`);
      for (const picture of answer.items ?? []) {
        show(picture);
        waiting.delete(picture.key);
      }
    } catch {
      // the next capture, or the next try, asks again
    } finally {
      asking = false;
    }
  }

  function again() {
    window.clearTimeout(timer);
    if (!waiting.size || tries >= RETRIES) return;
    timer = window.setTimeout(() => refresh().then(again), 500 * 2 ** tries++);
  }

  return {
    /** The pictures already in the run's record. @param {any[]} pictures */
    seed(pictures) {
      pictures.forEach(show);
    },
    /** A `capture` event has come down: its picture has too. @param {any} event */
    captured(event) {
      waiting.add(`${event?.command_id ?? ""}:${event?.step ?? ""}`);
      tries = 0;
      refresh().then(again);
    },
    destroy() {
      window.clearTimeout(timer);
    },
  };
}
