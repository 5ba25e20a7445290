"""Synthetic footage with exact ground truth, the test bed of every stage.

* :mod:`pipeline.synthetic.motion` — a trial's motion from the linkage model;
* :mod:`pipeline.synthetic.raster` — its frames drawn exactly through a camera and a sensor,
  with the truth of each;
* :mod:`pipeline.synthetic.clips` — a whole trial written to a file with its truth (and faulty
  capture chains);
* :mod:`pipeline.synthetic.boards` — checkerboards and circle grids through a known lens;
* :mod:`pipeline.synthetic.scenes` — the scene matrix: seeded variety of looks, judged against
  the truth;
* :mod:`pipeline.synthetic.samples` — the shipped sample clips;
* :mod:`pipeline.synthetic.footage` — small rendered trials held in memory, shared by the
  tests and the benchmarks.
"""
