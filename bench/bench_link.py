"""The robot link on loopback: latency and throughput of 320x240 JPEG camera streams.

One process, pinned to one core, plays both ends (an `AgentLink` and a `ClientLink` on
127.0.0.1), so every figure is what one core does for both.

- Latency: frames sent at `--fps` (20) from capture (the time stamp in the header) to the
  client holding the decoded image; median and 95th percentile over `--frames`.
- Throughput: two streams ("left", "right") of 320x240 JPEGs sent and received as fast as
  the core allows, encoded and decoded on both ends, in frames per second, against the
  baseline in the same process: the same JPEG encode + decode with no link. The issue's
  target is two streams at 30 fps (60 frames/s) on one core.

    python bench/bench_link.py [--frames 400] [--fps 20]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _timing import pin_one_core


def test_image(seed: int) -> np.ndarray:
    """A 320x240 camera-like image: smooth shading plus texture (JPEG size like a real one)."""
    import cv2

    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(128, 60, (240, 320, 3)).astype(np.float32), (0, 0), 2)
    ramp = np.linspace(0, 80, 320, dtype=np.float32)[None, :, None]
    return np.clip(noise + ramp, 0, 255).astype(np.uint8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--fps", type=float, default=20.0)
    args = parser.parse_args()
    pin_one_core()
    import cv2

    cv2.setNumThreads(1)
    from visavoid.robot.link import AgentLink, ClientLink, free_address

    images = [test_image(s) for s in range(8)]
    address = free_address()
    with AgentLink(address) as agent, ClientLink(address) as client:
        for _ in range(200):  # subscription up
            agent.send_telemetry({"probe": 1.0})
            if client.recv(timeout_s=0.02) is not None:
                break
        while client.recv(timeout_s=0.05) is not None:
            pass
        # latency at the camera rate
        lat = []
        period = 1.0 / args.fps
        t_next = time.perf_counter()
        for i in range(args.frames):
            t_next += period
            agent.send_frame(images[i % 8], camera="front", frame=i, capture_t=time.time())
            msg = client.recv(timeout_s=1.0)
            if msg is not None and msg.type == "frame":
                msg.image()
                lat.append(1e3 * (time.time() - msg.header["capture_t"]))
            time.sleep(max(0.0, t_next - time.perf_counter()))
        # throughput: two streams, as fast as possible
        n = args.frames
        lost_before = client.sequence.lost
        t0 = time.perf_counter()
        received = 0
        for i in range(n):
            for cam in ("left", "right"):
                agent.send_frame(images[i % 8], camera=cam, frame=i, capture_t=time.time())
            while (msg := client.recv(timeout_s=0.0)) is not None:
                msg.image()
                received += 1
        t_last = time.perf_counter()
        while (msg := client.recv(timeout_s=1.0)) is not None:
            msg.image()
            received += 1
            t_last = time.perf_counter()
        link_s = t_last - t0
        lost = client.sequence.lost - lost_before
    # baseline: the same JPEG work without the link
    t0 = time.perf_counter()
    for i in range(n):
        for _ in range(2):
            bgr = cv2.cvtColor(images[i % 8], cv2.COLOR_RGB2BGR)
            _ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 85])
            cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    base_s = time.perf_counter() - t0
    jpeg_kb = len(buf) / 1024
    link_fps = received / link_s
    base_fps = 2 * n / base_s
    print(f"320x240 JPEG (quality 85, {jpeg_kb:.1f} KiB), one core, loopback")
    print(f"latency at {args.fps:g} fps, capture to decoded image: median "
          f"{statistics.median(lat):.2f} ms, 95th percentile {np.percentile(lat, 95):.2f} ms "
          f"over {len(lat)} frames (target median < 30 ms)")  # fmt: skip
    print(f"two streams flat out: {received} of {2 * n} frames received, {link_fps:.0f} per s "
          f"({lost} counted lost); target 60 frames/s: {link_fps / 60:.1f}x")  # fmt: skip
    print(f"the same JPEG encode + decode without the link: {base_fps:.0f} frames/s; "
          f"link / baseline = {link_fps / base_fps:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
