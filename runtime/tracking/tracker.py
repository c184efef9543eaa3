"""The tracking loop: frames → Estimator → one graspdb.pose/1 message per object seen, put on
``graspdb/pose/<object>`` with a zenoh publisher.

Each message is stamped with its frame's time (s, Unix epoch), carries frame "world" (the
extrinsic's target frame), source "aruco", the RMS reprojection error and the marker ids
used. An object that is not seen, or whose pose is rejected, gets no message in that frame:
subscribers see the stamp stop advancing and judge staleness with PoseMessage.age().
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from graspdb.runtime.pose_message import make_pose
from graspdb.runtime.session import pose_key
from graspdb.runtime.tracking.estimator import Estimator, FrameEstimate


def _ms_stats(values) -> dict:
    if not values:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    a = np.asarray(values) * 1e3
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


@dataclass(frozen=True)
class TrackerStats:
    frames: int
    frames_with_markers: int
    published: dict  # object → messages put
    rejected: dict  # object → poses refused (reprojection error, ambiguity)
    unknown_ids: dict  # marker id → frames it was seen in without being in the map
    detect_ms: dict  # median, p99, max per frame
    pose_ms: dict
    publish_ms: dict
    frame_ms: dict  # the whole step, detection to publication
    elapsed_s: float
    unheard: tuple[str, ...] = ()  # objects published while no subscriber matched their key

    def summary(self) -> str:
        pub = ", ".join(f"{k} {v}" for k, v in sorted(self.published.items())) or "none"
        rej = ", ".join(f"{k} {v}" for k, v in sorted(self.rejected.items()))
        lines = [f"{self.frames} frames in {self.elapsed_s:.2f} s, {self.frames_with_markers} "
                 f"with markers; published: {pub}" + (f"; rejected: {rej}" if rej else ""),
                 f"per frame: detection {self.detect_ms['median']:.2f} ms median "
                 f"({self.detect_ms['p99']:.2f} p99), pose {self.pose_ms['median']:.2f} ms, "
                 f"publish {self.publish_ms['median']:.3f} ms, total "
                 f"{self.frame_ms['median']:.2f} ms ({self.frame_ms['p99']:.2f} p99)"]
        if self.unknown_ids:
            lines.append("markers seen but not in the map: " + ", ".join(
                f"{k} ({v} frames)" for k, v in sorted(self.unknown_ids.items())))
        return "\n".join(lines)


@dataclass
class _Counts:
    frames: int = 0
    with_markers: int = 0
    published: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    unknown: Counter = field(default_factory=Counter)
    detect: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    publish: list = field(default_factory=list)
    total: list = field(default_factory=list)


class Tracker:
    """Publishes the estimator's poses on a zenoh session (which the caller owns and closes)."""

    def __init__(self, estimator: Estimator, session, frame: str = "world",
                 source: str = "aruco"):
        self.estimator, self.session = estimator, session
        self.frame, self.source = frame, source
        self._publishers: dict = {}
        for o in estimator.map.objects:  # declared up front: subscribers match before frame 1
            self._publisher(o.name)
        self._counts = _Counts()
        self._heard: set[str] = set()  # objects whose key had a subscriber when published
        self._started = time.perf_counter()

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` until every object's key has a subscriber; True if so."""
        deadline = time.monotonic() + timeout_s
        return all(wait_for_subscriber(p, max(0.0, deadline - time.monotonic()))
                   for p in self._publishers.values())

    def _publisher(self, obj: str):
        if obj not in self._publishers:  # declared once: a publisher per key is cheapest
            self._publishers[obj] = self.session.declare_publisher(pose_key(obj))
        return self._publishers[obj]

    def process(self, image, stamp: float | None = None, frame_index: int | None = None,
                image_name: str = "") -> FrameEstimate:
        """Estimate the poses in one frame and publish them (each message naming the frame:
        its index in the source and its file); returns the estimate."""
        t0 = time.perf_counter()
        est = self.estimator.estimate(image, stamp)
        t1 = time.perf_counter()
        for pose in est.poses:
            msg = make_pose(pose.object, pose.position, pose.quaternion_xyzw, frame=self.frame,
                            stamp=est.stamp, source=self.source,
                            reprojection_error_px=pose.reprojection_error_px,
                            markers=pose.markers, frame_index=frame_index, image=image_name)
            pub = self._publisher(pose.object)
            pub.put(msg.to_json())
            self._counts.published[pose.object] += 1
            if pose.object not in self._heard and pub.matching_status.matching:
                self._heard.add(pose.object)  # some subscriber was there to receive it
        t2 = time.perf_counter()
        c = self._counts
        c.frames += 1
        c.with_markers += bool(est.detected_ids)
        c.rejected.update(r.object for r in est.rejected)
        c.unknown.update(set(est.unknown_ids))
        c.detect.append(est.detect_s)
        c.pose.append(est.pose_s)
        c.publish.append(t2 - t1)
        c.total.append(t2 - t0)
        return est

    def run(self, frames: Iterable, max_frames: int | None = None,
            rate_hz: float | None = None, stop: threading.Event | None = None,
            on_estimate: Callable | None = None) -> TrackerStats:
        """Process Frame objects (runtime.tracking.sources) until the source ends, ``max_frames``
        or ``stop`` is set; ``rate_hz`` paces a file source (a camera paces itself)."""
        period = 1.0 / rate_hz if rate_hz else 0.0
        next_t = time.perf_counter()
        for n, frame in enumerate(frames):
            if (max_frames is not None and n >= max_frames) or (stop is not None and stop.is_set()):
                break
            if period:
                now = time.perf_counter()
                if next_t > now:
                    time.sleep(next_t - now)
                next_t = max(next_t, now) + period  # late frames do not pile up a backlog
                frame_stamp = time.time()  # paced replay: stamped when it is shown
            else:
                frame_stamp = frame.stamp
            est = self.process(frame.image, frame_stamp, frame.index, frame.name)
            if on_estimate is not None:
                on_estimate(frame, est)
        return self.stats()

    def stats(self) -> TrackerStats:
        c = self._counts
        return TrackerStats(c.frames, c.with_markers, dict(c.published), dict(c.rejected),
                            dict(c.unknown), _ms_stats(c.detect), _ms_stats(c.pose),
                            _ms_stats(c.publish), _ms_stats(c.total),
                            time.perf_counter() - self._started,
                            tuple(sorted(set(c.published) - self._heard)))

    def close(self) -> None:
        for pub in self._publishers.values():
            pub.undeclare()
        self._publishers.clear()


def wait_for_subscriber(publisher, timeout_s: float) -> bool:
    """Wait until some subscriber matches ``publisher`` (zenoh matching status), up to
    ``timeout_s``; True if one did. A one-shot put before that is lost."""
    deadline = time.monotonic() + timeout_s
    while True:
        if publisher.matching_status.matching:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
