"""Pose samples of a run: what the checker needs of the rover's telemetry, kept durably.

Telemetry passes the link in memory; the recorder keeps a thinned copy (at most a few samples a
second per source, a bounded number per run) so that objectives are checked, and re-checked,
from the stored record. Times are seconds since the epoch (floats: cheap to read in bulk).
"""

from __future__ import annotations

from sqlalchemy import Float, ForeignKey, Index, String
from sqlalchemy.orm import Mapped, mapped_column

from server.core.database import Base


class RunPose(Base):
    __tablename__ = "run_poses"
    __table_args__ = (Index("ix_run_poses_run_id_t", "run_id", "t"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    t: Mapped[float] = mapped_column(Float)  # when it reached the server [s since the epoch]
    source: Mapped[str] = mapped_column(String(8))  # record.PoseSource
    x: Mapped[float] = mapped_column(Float)  # [m], yard frame
    y: Mapped[float] = mapped_column(Float)
    theta: Mapped[float] = mapped_column(Float)  # [rad]
    sigma_xy: Mapped[float] = mapped_column(Float, default=0.0)  # [m]
    sigma_theta: Mapped[float] = mapped_column(Float, default=0.0)  # [rad]
