"""The mobile base's brain I/O: its `/act` request body (camera frame, lidar/odometry sensor context).
Its answer check, the twist parser, is brain.parse_act_response; the arm's pair is armbrain.py."""

from __future__ import annotations

from .coordinator import b64
from .image import jpeg_for_brain
from .settings import CerebellumSettings
from .simlink import ObsRecord


class NavRequests:
    """The mobile base's `/act` body: the camera frame and the lidar/odometry sensor context."""

    def __init__(self, cfg: CerebellumSettings) -> None:
        self.cfg = cfg

    skips_frames_for_blind_brains = False   # the no-brain dark-image check looks at the frames the brain gets

    def body(self, rec: ObsRecord, instruction: str, obs_age: float,
             images_ignored: bool = False) -> tuple[dict[str, object] | None, float]:
        frame_age = obs_age + max(0.0, rec.sim_time - rec.frame_stamp) if rec.frame_stamp else obs_age
        jpeg = jpeg_for_brain(rec.jpeg, self.cfg.jpeg_quality, self.cfg.reencode_jpeg) if rec.jpeg else None
        if jpeg is None:
            return None, frame_age
        body: dict[str, object] = {"instruction": instruction, "image_b64": b64(jpeg)}
        ctx = self._sensor_context(rec, obs_age)
        if ctx is not None:
            body["sensor_context"] = ctx
        return body, frame_age

    def _sensor_context(self, rec: ObsRecord, obs_age: float) -> dict[str, object] | None:
        if not self.cfg.send_sensor_context:
            return None
        scan_age = obs_age + max(0.0, rec.sim_time - rec.scan.stamp)
        ctx: dict[str, object] = {"source": "laser_scan",
                                  "scan": rec.scan.summary(self.cfg.obstacle_distance_m, scan_age)}
        if rec.odom_v is not None and rec.odom_omega is not None:
            ctx["odom"] = {"v": rec.odom_v, "omega": rec.odom_omega}   # a policy's velocity state
        if self.cfg.send_full_scan:   # version 2: every ray and the odometry pose (a mapping brain's input)
            ctx["version"] = 2
            ctx["scan_full"] = rec.scan.full()
            if rec.pose is not None and rec.pose.finite:
                ctx["pose"] = rec.pose.context()
        return ctx
