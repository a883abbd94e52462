"""The other clients of the Foxglove issue: the real sim rover daemon, and roslibjs in Chromium.

- `marsyard-rover --backend sim` as a subprocess: Lichtblick's libraries (tests/node) list
  its topics with definitions and decode its /odom from cbor-raw, equal to its JSON.
- roslibjs's browser build in a real Chromium, subscribed with `compression: "cbor"`: the
  odometry and the camera come as CBOR (typed arrays, bytes) and equal what JSON carries.
"""

from __future__ import annotations

import asyncio
import base64
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.rover_agent.test_daemon_e2e import start_daemon
from tests.server.link.conftest import World
from tests.server.link.test_foxglove import (
    CAMERA,
    DELAY_S,
    NODE_DIR,
    NODE_TESTS,
    as_json,
    fake_rover,
    find,
    run_player,
    same_numbers,
)
from tests.web.support import CHROMIUM, CHROMIUM_ARGS

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

ROSLIB_BUILD = NODE_DIR / "node_modules" / "@lichtblick" / "roslibjs" / "build" / "roslib.js"


@NODE_TESTS
@pytest.mark.slow
async def test_lichtblick_reads_the_sim_rover_daemon(
    world_factory: Callable[..., Any], tmp_path: Path
) -> None:
    world: World = await world_factory(uplink_delay_s=DELAY_S, downlink_delay_s=DELAY_S)
    daemon = start_daemon(world, tmp_path)
    try:
        options = {"url": world.run_url(world.student), "topics": ["/odom"], "count": 4}
        player: dict[str, Any] = {}
        for _attempt in range(30):  # until the daemon has connected and advertised
            player = await run_player({**options, "within_ms": 60_000})
            if "/odom" in player["listing"]["topics"]:
                break
            await asyncio.sleep(0.5)
    finally:
        daemon.terminate()
        await asyncio.to_thread(daemon.wait, 15)
    assert player["outcome"] == "done", player["decoded"]
    listing = player["listing"]
    listed = dict(zip(listing["topics"], listing["types"], strict=True))
    assert listed["/odom"] == "nav_msgs/Odometry"
    assert listed["/marsyard/events"] == "marsyard_msgs/Event"
    assert listed["/marsyard/status"] == "marsyard_msgs/RoverStatus"
    assert player["parseErrors"] == [] and all(listing["typedefs_full_text"])
    for item in player["decoded"]["/odom"]:
        message = as_json(item["message"])
        carried = find(player["carried"]["/odom"], lambda m: m["header"]["stamp"],
                       message["header"]["stamp"])  # fmt: skip
        assert carried is not None, "a decoded /odom did not come as JSON too"
        assert same_numbers(message, carried["message"])


BROWSER_SCRIPT = """async ({url, topics}) => {
  const ROSLIB = window.roslib;  // the UMD build's global
  const connect = () => new Promise((resolve, reject) => {
    const ros = new ROSLIB.Ros({url});
    ros.on("connection", () => resolve(ros));
    ros.on("error", reject);
  });
  const plain = (value) => {
    if (value instanceof Uint8Array) {
      let text = "";
      for (const byte of value) text += String.fromCharCode(byte);
      return {base64: btoa(text)};
    }
    if (ArrayBuffer.isView(value)) {
      return {typed: value.constructor.name, values: Array.from(value)};
    }
    if (Array.isArray(value)) return value.map(plain);
    if (value && typeof value === "object") {
      return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
    }
    return value;
  };
  const cbor = await connect();
  const json = await connect();
  const got = {};
  await Promise.all(topics.map(async (name) => {
    got[name] = {cbor: [], json: []};
    // JSON first, so that every message the cbor subscription takes comes as JSON too
    await new Promise((heard) => new ROSLIB.Topic({ros: json, name}).subscribe((m) => {
      got[name].json.push(m);
      heard();
    }));
    await new Promise((resolve) => {
      new ROSLIB.Topic({ros: cbor, name, compression: "cbor"}).subscribe((m) => {
        got[name].cbor.push(plain(m));
        if (got[name].cbor.length === 4) resolve();
      });
    });
  }));
  // the JSON connection is another socket and may be behind: wait until it has carried
  // every message the cbor one took (the test's own deadline bounds this)
  const caughtUp = () => topics.every((name) => got[name].cbor.every(
    (m) => got[name].json.some((j) => j.header.seq === m.header.seq)));
  while (!caughtUp()) await new Promise((resolve) => setTimeout(resolve, 50));
  cbor.close();
  json.close();
  return got;
}"""


def untyped(value: Any) -> Any:
    """The browser's typed arrays as lists, bytes as base64 (rosbridge's JSON form)."""
    if isinstance(value, dict):
        if set(value) == {"typed", "values"}:
            return value["values"]
        return as_json({key: untyped(item) for key, item in value.items()})
    if isinstance(value, list):
        return [untyped(item) for item in value]
    return value


@NODE_TESTS
@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get chromium)")
async def test_roslibjs_in_chromium_reads_cbor(world_factory: Callable[..., Any]) -> None:
    from playwright.async_api import async_playwright

    world: World = await world_factory(uplink_delay_s=0.5, downlink_delay_s=0.5)
    topics = ["/odom", CAMERA]
    async with fake_rover(world), async_playwright() as playwright:
        browser = await playwright.chromium.launch(
            executable_path=str(CHROMIUM), args=CHROMIUM_ARGS
        )
        try:
            page = await browser.new_page()
            await page.add_script_tag(path=str(ROSLIB_BUILD))
            url = world.run_url(world.student)
            got = await asyncio.wait_for(
                page.evaluate(BROWSER_SCRIPT, {"url": url, "topics": topics}), 120
            )
        finally:
            await browser.close()
    odom = got["/odom"]["cbor"][0]
    assert odom["pose"]["covariance"]["typed"] == "Float64Array"  # rosbridge's typed arrays
    picture = got[CAMERA]["cbor"][0]
    assert set(picture["data"]) == {"base64"}  # a Uint8Array, not base64 text
    assert base64.b64decode(picture["data"]["base64"])[:2] == b"\xff\xd8"  # a JPEG
    for topic in topics:
        for message in got[topic]["cbor"]:
            seq = message["header"]["seq"]
            carried = next((m for m in got[topic]["json"] if m["header"]["seq"] == seq), None)
            assert carried is not None, f"{topic} #{seq} did not come as JSON too"
            assert same_numbers(untyped(message), carried), topic
