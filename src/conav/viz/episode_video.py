"""Record an episode as it runs: the team's top-view map next to each robot's RGB view (as Fig. 3)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from conav.core.config import TeamConfig
from conav.core.types import Episode, Observation
from conav.viz.plots import render_episode_summary
from conav.viz.topview import CropBox, crop_box_for_world_bounds, render_topview
from conav.viz.video import EpisodeRecorder, ffmpeg_available, save_image


def _stem(episode: Episode) -> str:
    text = f"{episode.scene_id}_ep{episode.episode_id}"
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


class EpisodeVideo:
    """A step hook for ``run_episode`` that streams frames to ``<out>/<scene>_ep<id>.mp4``."""

    def __init__(self, out_dir: Path, episode: Episode, config: TeamConfig) -> None:
        self.out_dir = out_dir
        self.episode = episode
        self.config = config
        suffix = ".mp4" if ffmpeg_available() else ".gif"
        self.video_path = out_dir / f"{_stem(episode)}{suffix}"
        self.summary_path = out_dir / f"{_stem(episode)}_summary.png"
        out_dir.mkdir(parents=True, exist_ok=True)
        self.recorder = EpisodeRecorder(self.video_path, fps=8)
        self._crop: CropBox | None = None
        self._last: tuple[Any, Any] | None = None

    def on_step(self, step: int, observations: list[Observation], agent: Any, sim: Any) -> None:
        snap = agent.snapshot
        if snap is None:
            return
        if self._crop is None:
            lo, hi = sim.scene.bounds
            self._crop = crop_box_for_world_bounds(snap.geometry, lo[0], lo[1], hi[0], hi[1])
        st = agent.state
        goals = [r.goal for r in st.robots] if st.robots else []
        paths = [list(map(tuple, p)) for p in sim.paths]
        img = render_topview(
            snap,
            list(sim.true_poses),
            paths=paths,
            frontiers=st.frontiers,
            goals=goals,
            target_category=self.episode.object_category,
            step=step,
            crop_box=self._crop,
            mode="blend",
        )
        self.recorder.add_frame(img, [o.rgb for o in observations])
        self._last = (snap, sim)

    def finish(self, record: dict[str, Any] | None = None) -> list[Path]:
        """Close the video and write a summary image (with the episode's metrics); returns the files."""
        files = []
        if self.recorder.frame_count:
            files.append(self.recorder.save())
        if self._last is not None:
            snap, sim = self._last
            img = render_episode_summary(
                snap,
                [list(map(tuple, p)) for p in sim.paths],
                list(sim.true_poses),
                self.episode,
                stop_robot=sim.stop_robot,
                steps=sim.step_count,
                mode="blend",
            )
            files.append(save_image(img, self.summary_path))
        return files
