"""Frames in: open a clip and stream its frames, one at a time, on its true clock.

* :mod:`pipeline.frames.source` — the readers' common contract (:class:`VideoSource`), the
  read-ahead thread and the clock of a container's timestamps;
* :mod:`pipeline.frames.video` — :func:`~pipeline.frames.video.open_video`: video files
  (PyAV, OpenCV), folders of numbered images;
* :mod:`pipeline.frames.highspeed` — high-speed cameras' own files (Photron MRAW, Phantom
  cine).
"""
