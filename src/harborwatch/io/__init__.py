"""Input and output at the edges of the pipeline.

* :mod:`.sources` -- ``open_source(spec, fps=None)``: scenario folders, video files, folders of images,
  cameras and network streams as iterables of :class:`harborwatch.Frame`;
* :mod:`.sinks` -- :class:`RunWriter`: the run folder (tracks.csv, tracks_mot.txt, collisions.csv,
  annotated.mp4, summary.json), written row by row.
"""

from .sinks import COLLISION_COLUMNS, TRACK_COLUMNS, RunWriter, VideoWriter
from .sources import (FrameListSource, FrameSource, ImageFolderSource, SourceError, VideoSource, open_source,
                      read_scenario_meta)

__all__ = ["open_source", "SourceError", "FrameSource", "FrameListSource", "VideoSource", "ImageFolderSource",
           "read_scenario_meta", "RunWriter", "VideoWriter", "TRACK_COLUMNS", "COLLISION_COLUMNS"]
