"""Markers: the robot found in the first frame (:mod:`pipeline.markers.detect`), one marker's
centre measured in any frame (:mod:`pipeline.markers.centre`), and the compiled loops they run
(:mod:`pipeline.markers.rays`: the edge along rays; :mod:`pipeline.markers.layers`: the
smeared layer model).
"""
